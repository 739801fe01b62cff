"""The closed loop of the whole machine: one :class:`~.controller_laws.FunctionLaw` per function
against a :class:`~.controller_reference.MachineReference`, the common scale, the integrators
held in saturation (:mod:`.controller_laws` gives the rule). The same object runs on the bus
(:class:`~.controller.MachineController`) and in the ideal loop (:mod:`.controller_ideal`)."""
from __future__ import annotations

from collections.abc import Mapping

from hydrahil.machine.controller_laws import (
    FunctionLaw,
    common_scale,
    default_laws,
    pump_flow_l_min,
    rated_flows,
    wrapped,
)
from hydrahil.machine.controller_reference import MachineReference
from hydrahil.plants.machine.parameters import MachineParams


class MachineLaw:
    """The closed loop of every function at once (module docstring).

    Parameters
    ----------
    params : MachineParams
    reference : MachineReference
    function_laws : mapping, optional
        Function -> law (default :func:`default_laws`).
    period_s : float
        Sampling time [s].

    Attributes
    ----------
    scale : float
        The common factor of the last step [-].
    held : bool
        Whether the last step held the integrators.
    """

    def __init__(self, params: MachineParams, reference: MachineReference,
                 function_laws: Mapping[str, FunctionLaw] | None = None, period_s: float = 0.02):
        self.reference, self.period_s = reference, period_s
        self.laws = dict(function_laws or default_laws(params))
        self.motors = {f.name for f in params.functions if f.is_motor}
        self.flows = rated_flows(params)
        self.pump_l_min = pump_flow_l_min(params)
        self.scale, self.held = 1.0, False

    def error(self, name: str, t: float, position: float) -> float:
        """Reference less ``position`` of ``name`` at ``t`` [s] [m or rad; wrapped for a motor]."""
        error = self.reference.position_at(name, t) - position
        return wrapped(error) if name in self.motors else error

    def step(self, t: float, positions: Mapping[str, float], limited: bool,
             pump_l_min: float | None = None) -> dict[str, float]:
        """Commands [%] at reference time ``t`` [s] of the functions whose ``positions`` [m or rad] are
        given; ``limited``: a section or the pump reports its flow limit; ``pump_l_min``: the flow the
        pump delivers at most now [l/min] (default: its full flow)."""
        errors = {name: self.error(name, t, x) for name, x in positions.items()}
        raw = {name: self.laws[name].raw(e, self.reference.feedforward_at(name, t)) for name, e in errors.items()}
        self.scale = common_scale(raw, self.flows, self.pump_l_min if pump_l_min is None else pump_l_min)
        self.held = self.scale < 1.0 or limited
        if not self.held:
            for name, e in errors.items():
                self.laws[name].integrate(e, self.period_s)
        return {name: self.scale * u for name, u in raw.items()}
