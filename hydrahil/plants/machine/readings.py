"""What a machine's sensors and valve sections read, computed beside the physics.

The held-interval kernel fills the sensor array at its new state, so that a plant tick
reads it as one list instead of indexing and scaling state and flows in Python.
"""
from __future__ import annotations

import numpy as np

from hydrahil.jit import jitable
from hydrahil.plants.machine import layout as L

BAR_PER_PA = 1e-5
LITRE_PER_MIN_PER_M3_S = 6e4

#: The pump's sensors, first in the sensor array.
PUMP_SENSORS = ("PumpPressure", "LSPressure", "PumpFlow", "PumpDisplacement")
#: Each function's sensors, after its name, in the order of the sensor array.
FUNCTION_SENSORS = ("Position", "Velocity", "PressureA", "PressureB", "Spool", "Flow")


@jitable
def fed_flow(state: np.ndarray, commands: np.ndarray, values: np.ndarray, flows: np.ndarray,
             i: int) -> tuple[float, float]:
    """``(spool, flow)`` of section ``i``: its opening [-] (the lagged spool, or the command of an ideal
    one) and the flow into the port it feeds [m^3/s] (positive into A, negative into B)."""
    if values[L.FUNCTIONS + i * L.FUNCTION_SIZE + L.SPOOL_LAG] > 0.0:
        spool = state[L.PUMP_STATES + i * L.FUNCTION_STATES + L.SPOOL]
    else:
        spool = commands[i]
    out = L.PUMP_FLOWS + i * L.FUNCTION_FLOWS
    return spool, flows[out + L.PORT_A_FLOW] if spool >= 0.0 else -flows[out + L.PORT_B_FLOW]


@jitable
def sensor_size(values: np.ndarray) -> int:
    """Length of the sensor array of the machine ``values`` describes."""
    return len(PUMP_SENSORS) + int(values[L.N_FUNCTIONS]) * len(FUNCTION_SENSORS)


@jitable
def fill_sensors(state: np.ndarray, commands: np.ndarray, values: np.ndarray, flows: np.ndarray,
                 out: np.ndarray) -> None:
    """Fill ``out`` with the sensors' readings (:data:`PUMP_SENSORS`, then :data:`FUNCTION_SENSORS` per
    function): pressures [bar], flows [l/min], displacement and spool [%], positions and rates in SI."""
    out[0] = state[L.PUMP_PRESSURE] * BAR_PER_PA
    out[1] = flows[L.LS_PRESSURE] * BAR_PER_PA
    out[2] = flows[L.PUMP_FLOW] * LITRE_PER_MIN_PER_M3_S
    out[3] = 100.0 * state[L.PUMP_EPS]
    for i in range(int(values[L.N_FUNCTIONS])):
        at = L.PUMP_STATES + i * L.FUNCTION_STATES
        spool, fed = fed_flow(state, commands, values, flows, i)
        base = len(PUMP_SENSORS) + i * len(FUNCTION_SENSORS)
        out[base] = state[at + L.POSITION]
        out[base + 1] = state[at + L.RATE]
        out[base + 2] = state[at + L.PRESSURE_A] * BAR_PER_PA
        out[base + 3] = state[at + L.PRESSURE_B] * BAR_PER_PA
        out[base + 4] = 100.0 * spool
        out[base + 5] = fed * LITRE_PER_MIN_PER_M3_S
