"""The binding file that runs an exported FMU back as the plant of its own drive.

``hydrahil export-fmu --binding-out FILE.toml`` writes it beside the FMU: the drive's
own CAN matrix bound signal by signal (``dbc``, ``[signals]``, ``[messages]``) and the
``[fmu]`` table of the FMU plant::

    [fmu]
    file = "valve_cylinder.fmu"          # relative to this file

    [fmu.inputs]                         # role -> FMU input
    ValveCommand = "ValveCommand"        # the command signal (FMU: 1, CAN: %)
    load_force = "F0"                    # N
    supply_pressure = "Ps"               # Pa

    [fmu.outputs]                        # sensor signal -> FMU output
    PistonPosition = "PistonPosition"    # m
    PressureA = "PressureA"              # FMU: Pa, CAN: bar

    [fmu.parameters]                     # FMU parameter = start value [SI]
    m = 12.3                             # kg

    [fmu.start]                          # start values by name
    x0 = 0.0                             # m, the initial position
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from hydrahil.drives import Drive
from hydrahil.fmu_export.describe import INPUT_PARAMETERS
from hydrahil.fmu_export.interface import PlantInterface, Variable
from hydrahil.nodes.factory import load_matrix


def binding_text(interface: PlantInterface, drive: Drive, fmu: Path, binding: Path) -> str:
    """The TOML text of the binding at ``binding`` that runs the FMU at ``fmu`` as ``drive``'s plant."""
    codec = load_matrix(drive)
    signals = {c.name: f"{codec.message_for_signal(c.name).name}.{c.name}" for c in drive.contract}
    messages = {"sensor": list(drive.sensor_messages), "command": list(drive.command_messages),
                "plant_status": drive.plant_status, "controller_status": drive.controller_status}
    inputs = {v.key if v.kind == "command" else INPUT_PARAMETERS[v.key]: v
              for v in interface.variables if v.causality == "input"}
    lines = [f"# hydrahil's {drive.name} plant as an FMU (hydrahil export-fmu), on the drive's own CAN matrix",
             f"dbc = {_string(_relative(drive.dbc, binding))}", "", "[signals]"]
    lines += [f"{name} = {_string(target)}" for name, target in signals.items()]
    lines += ["", "[messages]"]
    lines += [f"{key} = {json.dumps(value)}" for key, value in messages.items() if value is not None]
    lines += ["", "[fmu]", f"file = {_string(_relative(fmu, binding))}", "", "[fmu.inputs]"]
    lines += [_entry(role, v) for role, v in inputs.items()]
    lines += ["", "[fmu.outputs]"]
    lines += [_entry(v.key, v) for v in interface.of_kind("sensor")]
    lines += ["", "[fmu.parameters]"]
    lines += [_value(v) for v in interface.of_kind("parameter") if v.causality == "parameter"]
    lines += ["", "[fmu.start]"]
    lines += [_value(v) for v in interface.of_kind("x0")]
    return "\n".join(lines) + "\n"


def _entry(key: str, variable: Variable) -> str:
    return f"{key} = {_string(variable.name)}  # {_units(variable)}"


def _value(variable: Variable) -> str:
    return f"{variable.name} = {variable.start!r}  # {_units(variable)}"


def _units(variable: Variable) -> str:
    return f"FMU: {variable.unit}, CAN: {variable.display_unit}" if variable.display_unit else variable.unit


def _relative(path: Path, binding: Path) -> str:
    """``path`` relative to the folder of ``binding`` (absolute where no relative path exists)."""
    try:
        return Path(os.path.relpath(path.resolve(), binding.resolve().parent)).as_posix()
    except ValueError:   # another drive (Windows)
        return path.resolve().as_posix()


def _string(text: str) -> str:
    return json.dumps(text)   # a TOML basic string is a JSON string
