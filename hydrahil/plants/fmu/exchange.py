"""The per-tick FMI calls straight through ctypes: the command in, one step, the outputs out.

FMPy's methods build new ctypes arrays and wrap each call in Python on every call (about
15 us each here); :class:`TickExchange` builds the value-reference and value arrays once
and calls the FMU's functions (as FMPy loaded them, with their argument types) directly,
checking each status as FMPy does: above warning is a :class:`~hydrahil.errors.PlantDiverged` naming the call.
"""
from __future__ import annotations

from collections.abc import Sequence
from ctypes import byref, c_bool, c_double, c_uint
from typing import Any

from hydrahil.errors import PlantDiverged
from hydrahil.plants.fmu.instance import FmuInstance

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_WARNING = 1


class TickExchange:
    """Set the held command, step, read the outputs of ``instance`` by value references.

    Parameters
    ----------
    instance : FmuInstance
    commands, outputs : sequence of int
        Value references of the command inputs and of the outputs read after each step.
    """

    def __init__(self, instance: FmuInstance, commands: Sequence[int], outputs: Sequence[int]):
        self.instance = instance
        fmu = instance.fmu
        prefix = "fmi3" if instance.fmi3 else "fmi2"
        functions: dict[str, Any] = fmu._functions   # FMPy's loaded functions, argument types set
        self._component = fmu.component
        self._set = functions[f"{prefix}SetFloat64" if instance.fmi3 else "fmi2SetReal"]
        self._get = functions[f"{prefix}GetFloat64" if instance.fmi3 else "fmi2GetReal"]
        self._step = functions.get(f"{prefix}DoStep") if instance.co_simulation else None
        self._command_refs = (c_uint * len(commands))(*commands)
        self._command_values = (c_double * len(commands))()
        self._output_refs = (c_uint * len(outputs))(*outputs)
        self._output_values = (c_double * len(outputs))()
        self._n_commands, self._n_outputs = len(commands), len(outputs)
        # The value arguments after (component, refs, n): FMI 3.0 passes the values' count again.
        self._set_args = (self._command_values, self._n_commands) if instance.fmi3 else (self._command_values,)
        self._get_args = (self._output_values, self._n_outputs) if instance.fmi3 else (self._output_values,)
        # FMI 3.0 doStep's answers: event encountered, terminate, early return, last successful time
        self._event, self._terminate, self._early, self._last = c_bool(), c_bool(), c_bool(), c_double()

    def _check(self, name: str, status: int) -> None:
        if status > _WARNING:
            label = _STATUS[status] if 0 <= status < len(_STATUS) else "illegal return code"
            raise PlantDiverged(f"{name} failed with status {status} ({label})")

    def set_commands(self, values: Sequence[float]) -> None:
        """The command inputs [FMU units]."""
        if not self._n_commands:
            return
        self._command_values[:] = list(values)
        self._check("set command", self._set(self._component, self._command_refs, self._n_commands, *self._set_args))

    def outputs(self) -> list[float]:
        """The outputs [FMU units]."""
        self._check("get outputs", self._get(self._component, self._output_refs, self._n_outputs, *self._get_args))
        return self._output_values[:]

    def do_step(self, t: float, dt: float) -> None:
        """One co-simulation step from ``t`` over ``dt`` [s]."""
        assert self._step is not None, "a co-simulation FMU steps itself"
        if self.instance.fmi3:
            status = self._step(self._component, t, dt, True, byref(self._event), byref(self._terminate),
                                byref(self._early), byref(self._last))
            self._check("fmi3DoStep", status)
            if self._terminate.value:
                raise PlantDiverged("fmi3DoStep asked to terminate")
        else:
            self._check("fmi2DoStep", self._step(self._component, t, dt, 1))
