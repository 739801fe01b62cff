"""A machine at rest: spools closed, each load held by its ports' pressures, the pump at stand-by."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from hydrahil.errors import ConfigError
from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.linkage import linkage_loads
from hydrahil.plants.machine.parameters import MachineParams


def rest_state(params: MachineParams, positions: Mapping[str, float]) -> np.ndarray:
    """The state array at rest at ``positions`` [m or rad per function name; default 0].

    A cylinder's load is held by the chamber it pushes on, the other at tank pressure; the
    load-sensing pump at stand-by (margin pressure, displacement covering its leakage), the
    fixed pump unloading its whole flow.

    Raises
    ------
    ConfigError
        A position outside its stroke, or a load the port reliefs cannot hold.
    """
    values = params.values
    state = np.zeros(L.PUMP_STATES + len(params.functions) * L.FUNCTION_STATES)
    for i, f in enumerate(params.functions):
        state[L.PUMP_STATES + i * L.FUNCTION_STATES + L.POSITION] = x = positions.get(f.name, 0.0)
        if not f.is_motor and not 0.0 <= x <= f.stroke:
            raise ConfigError(f"{f.name}: initial position {x} m is outside the stroke 0..{f.stroke} m")
    loads = (0.0,) * 7
    if params.linkage is not None:
        roles = {f.joint: state[L.PUMP_STATES + i * L.FUNCTION_STATES] for i, f in enumerate(params.functions)}
        loads = linkage_loads(roles.get("boom", 0.0), roles.get("arm", 0.0), roles.get("bucket", 0.0), values)
    for i, f in enumerate(params.functions):
        at = L.PUMP_STATES + i * L.FUNCTION_STATES
        role = {"boom": 0, "arm": 1, "bucket": 2}.get(f.joint)
        pushing = f.force - (loads[2 * role] if role is not None else 0.0)   # opposing extension [N]
        if f.is_motor:
            pushing = 0.0
        if pushing >= 0.0:
            state[at + L.PRESSURE_A] = pushing / f.area_a
        else:
            state[at + L.PRESSURE_B] = -pushing / f.area_b
        if max(state[at + L.PRESSURE_A], state[at + L.PRESSURE_B]) >= f.port_relief:
            raise ConfigError(f"{f.name}: the port reliefs ({f.port_relief * 1e-5:.0f} bar) cannot hold its load "
                              f"at the initial positions")
    pump = params.pump
    if pump.kind == "load-sensing":
        state[L.PUMP_PRESSURE] = pump.margin
        state[L.PUMP_EPS] = state[L.PUMP_INTEGRAL] = pump.leakage * pump.margin / pump.max_flow
    else:
        # the unloading valve passes the flow the leakage leaves: max_flow - Cp p = K (p - margin)
        state[L.PUMP_PRESSURE] = (pump.max_flow + pump.unload_gain * pump.margin) / (pump.unload_gain + pump.leakage)
        state[L.PUMP_EPS] = 1.0
    return state
