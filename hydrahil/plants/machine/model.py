"""The machine's right-hand side, its stiffness bound and one held-command interval.

States (SI, :mod:`.layout`): the pump pressure ``ps`` [Pa], the displacement fraction
``eps`` [-] and the LS controller's integral [-]; per function the position ``x`` [m]
(motor: [rad]), its rate ``v``, the port pressures ``pa``, ``pb`` [Pa] and the spool
opening ``s`` [-]. Inputs: one command per section in [-1, 1] of its rated flow.

    dps/dt = beta / Vs (eps D n - Cp ps - sum q_supply - q_relief - q_unload)
    deps/dt = (eps_cmd - eps) / tau_sw            (load-sensing; fixed pump: eps = 1)
    dpa/dt = beta / Va (q_a - Aa v - Cl (pa - pb) + q_makeup,a - q_relief,a),  Va = V0a + Aa x
    dpb/dt = beta / Vb (q_b + Ab v + Cl (pa - pb) + q_makeup,b - q_relief,b),  Vb = V0b + Ab (L - x)
    m dv/dt = Aa pa - Ab pb - d v - F + F_linkage
    ds/dt  = (sat(u) - s) / tau_s                 (s = sat(u) when tau_s = 0)

A motor's chamber volumes do not change with its angle and it has no end stops.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hydrahil.jit import Kernel, jitable, larger, smaller
from hydrahil.plants.eha import orifice_slope
from hydrahil.plants.end_stops import stop_at_ends
from hydrahil.plants.integrators import RK4_LAMBDA_H, substeps_for
from hydrahil.plants.lag import lagged
from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.hydraulics import above, load_pressure, ls_controller, ls_weight, section_flows
from hydrahil.plants.machine.linkage import linkage_loads
from hydrahil.plants.machine.readings import fill_sensors
from hydrahil.plants.valve_cylinder import symmetric_clip


@jitable
def spool_opening(state: np.ndarray, commands: np.ndarray, values: np.ndarray, i: int) -> tuple[float, float]:
    """``(s, ds/dt)`` of function ``i``: the lagged spool, or the clipped command for an ideal one."""
    base = L.FUNCTIONS + i * L.FUNCTION_SIZE
    return lagged(symmetric_clip(commands[i], 1.0), state[L.PUMP_STATES + i * L.FUNCTION_STATES + L.SPOOL],
                  values[base + L.SPOOL_LAG])


@jitable
def ls_pressure(state: np.ndarray, commands: np.ndarray, values: np.ndarray) -> float:
    """The LS network's pressure [Pa]: the highest load pressure as the sections' LS ports pass it
    (:func:`~.hydraulics.ls_weight`), or tank."""
    highest = 0.0
    for i in range(int(values[L.N_FUNCTIONS])):
        at = L.PUMP_STATES + i * L.FUNCTION_STATES
        s = spool_opening(state, commands, values, i)[0]
        highest = larger(highest, ls_weight(s, values[L.LS_THRESHOLD])
                         * load_pressure(s, state[at + L.PRESSURE_A], state[at + L.PRESSURE_B]))
    return highest


@jitable
def role_positions(state: np.ndarray, values: np.ndarray) -> tuple[float, float, float]:
    """Piston positions of the boom, arm and bucket cylinders [m] (0 where the machine has none)."""
    boom = arm = bucket = 0.0
    for i in range(int(values[L.N_FUNCTIONS])):
        role = values[L.FUNCTIONS + i * L.FUNCTION_SIZE + L.JOINT]
        x = state[L.PUMP_STATES + i * L.FUNCTION_STATES + L.POSITION]
        if role == L.BOOM:
            boom = x
        elif role == L.ARM:
            arm = x
        elif role == L.BUCKET:
            bucket = x
    return boom, arm, bucket


@jitable
def linked(values: np.ndarray) -> bool:
    """Whether the machine has an excavator linkage."""
    return values[L.LINKAGE + L.JOINT_SIZE + L.PIN_A] > 0.0


@jitable
def machine_loads(state: np.ndarray, values: np.ndarray) -> tuple[float, float, float, float, float, float, float]:
    """The linkage's loads at ``state`` (:func:`~.linkage.linkage_loads`), zeros without a linkage."""
    if not linked(values):
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    boom, arm, bucket = role_positions(state, values)
    return linkage_loads(boom, arm, bucket, values)


@jitable
def evaluate(state: np.ndarray, commands: np.ndarray, values: np.ndarray, rates: np.ndarray, flows: np.ndarray) -> None:
    """Fill ``rates`` with the state's rates [SI per s] and ``flows`` with the flows [m^3/s],
    the LS pressure [Pa] and the pump's saturation flag (:mod:`.layout`)."""
    evaluate_loaded(state, commands, values, machine_loads(state, values), rates, flows)


@jitable
def evaluate_loaded(state: np.ndarray, commands: np.ndarray, values: np.ndarray,
                    loads: tuple[float, float, float, float, float, float, float], rates: np.ndarray,
                    flows: np.ndarray) -> None:
    """:func:`evaluate` with the linkage's ``loads`` (:func:`machine_loads`) given."""
    n = int(values[L.N_FUNCTIONS])
    beta, dp_lam = values[L.BETA], values[L.DP_LAM]
    ps, eps, integral = state[L.PUMP_PRESSURE], state[L.PUMP_EPS], state[L.PUMP_INTEGRAL]
    p_ls = ls_pressure(state, commands, values)
    has_linkage = linked(values)
    supply = 0.0
    for i in range(n):
        base = L.FUNCTIONS + i * L.FUNCTION_SIZE
        at = L.PUMP_STATES + i * L.FUNCTION_STATES
        out = L.PUMP_FLOWS + i * L.FUNCTION_FLOWS
        x, v, pa, pb = state[at + L.POSITION], state[at + L.RATE], state[at + L.PRESSURE_A], state[at + L.PRESSURE_B]
        s, ds = spool_opening(state, commands, values, i)
        q_in, q_a, q_b = section_flows(s, ps, p_ls, pa, pb, values[base + L.FLOW_A], values[base + L.FLOW_B],
                                       values[base + L.DP_RATED], values[base + L.OUT_A], values[base + L.OUT_B],
                                       values[base + L.POST] > 0.5, dp_lam)
        relief, relief_gain, makeup = values[base + L.PORT_RELIEF], values[base + L.PORT_RELIEF_GAIN], \
            values[base + L.MAKEUP_GAIN]
        relief_a, relief_b = above(pa, relief, relief_gain), above(pb, relief, relief_gain)
        makeup_a, makeup_b = above(-pa, 0.0, makeup), above(-pb, 0.0, makeup)
        leak = values[base + L.LEAKAGE] * (pa - pb)
        area_a, area_b = values[base + L.AREA_A], values[base + L.AREA_B]
        volume_a, volume_b = values[base + L.VOLUME_A], values[base + L.VOLUME_B]
        if values[base + L.KIND] == L.CYLINDER:
            volume_a += area_a * x
            volume_b += area_b * (values[base + L.STROKE] - x)
        force, mass = 0.0, values[base + L.MASS]
        role = values[base + L.JOINT]
        if has_linkage and role >= 0.0:
            if role == L.SWING:
                mass += loads[6]
            else:
                force = loads[2 * int(role)]
                mass += loads[2 * int(role) + 1]
        rates[at + L.POSITION] = v
        rates[at + L.RATE] = (area_a * pa - area_b * pb - values[base + L.DAMPING] * v - values[base + L.FORCE]
                              + force) / mass
        rates[at + L.PRESSURE_A] = beta / volume_a * (q_a - area_a * v - leak + makeup_a - relief_a)
        rates[at + L.PRESSURE_B] = beta / volume_b * (q_b + area_b * v + leak + makeup_b - relief_b)
        rates[at + L.SPOOL] = ds
        supply += q_in
        flows[out + L.SUPPLY_FLOW] = q_in
        flows[out + L.PORT_A_FLOW] = q_a
        flows[out + L.PORT_B_FLOW] = q_b
        flows[out + L.RELIEF_A] = relief_a
        flows[out + L.RELIEF_B] = relief_b
        flows[out + L.MAKEUP_A] = makeup_a
        flows[out + L.MAKEUP_B] = makeup_b
        flows[out + L.LEAK_FLOW] = leak
        flows[out + L.LINKAGE_FORCE] = force
        flows[out + L.MOVED_MASS] = mass
    pump = L.PUMP
    margin = values[pump + L.PUMP_MARGIN]
    if values[pump + L.PUMP_KIND] == L.LOAD_SENSING:
        command, d_integral, saturated = ls_controller(ps, p_ls, integral, margin, values[pump + L.PUMP_CUTOFF],
                                                       values[pump + L.PUMP_GAIN], values[pump + L.PUMP_INTEGRAL_TIME])
        d_eps = (command - eps) / values[pump + L.PUMP_SWASH_LAG]
        unload = 0.0
    else:
        d_integral, d_eps = 0.0, 0.0
        unload = above(ps, p_ls + margin, values[pump + L.PUMP_UNLOAD_GAIN])
        saturated = unload <= 0.0
    q_pump = eps * values[pump + L.PUMP_DISPLACEMENT] * values[pump + L.PUMP_SPEED] - values[pump + L.PUMP_LEAKAGE] * ps
    relief = above(ps, values[pump + L.PUMP_RELIEF], values[pump + L.PUMP_RELIEF_GAIN])
    rates[L.PUMP_PRESSURE] = beta / values[pump + L.PUMP_VOLUME] * (q_pump - supply - relief - unload)
    rates[L.PUMP_EPS] = d_eps
    rates[L.PUMP_INTEGRAL] = d_integral
    flows[L.PUMP_FLOW] = q_pump
    flows[L.RELIEF_FLOW] = relief
    flows[L.UNLOAD_FLOW] = unload
    flows[L.LS_PRESSURE] = p_ls
    flows[L.SATURATED] = 1.0 if saturated else 0.0


@jitable
def state_size(values: np.ndarray) -> int:
    """Length of the state array of the machine ``values`` describes."""
    return L.PUMP_STATES + int(values[L.N_FUNCTIONS]) * L.FUNCTION_STATES


@jitable
def flow_size(values: np.ndarray) -> int:
    """Length of the flow array :func:`evaluate` fills."""
    return L.PUMP_FLOWS + int(values[L.N_FUNCTIONS]) * L.FUNCTION_FLOWS


@jitable
def orifice_conductance(gain: float, dp: float, dp_lam: float) -> float:
    """Slope of ``gain * orifice_root`` at a drop of ``dp`` [Pa] [m^3/(s Pa)]."""
    return gain * orifice_slope(dp, dp_lam)


@jitable
def spectral_radius(state: np.ndarray, commands: np.ndarray, values: np.ndarray, flows: np.ndarray) -> float:
    """Upper bound of the Jacobian's spectral radius near ``state`` [1/s]: the stiffest function
    (hydraulic natural frequency, viscous rate, the orifice, relief, check-valve and leakage
    rates of its smaller chamber, its spool lag) plus the supply's (pump loop, swash lag,
    the pressure-decay rate of every metering edge, relief and unloading valves). ``flows``
    must be those :func:`evaluate` gave at ``state`` (moved masses)."""
    n = int(values[L.N_FUNCTIONS])
    beta, dp_lam = values[L.BETA], values[L.DP_LAM]
    ps = state[L.PUMP_PRESSURE]
    worst, metering = 0.0, 0.0
    for i in range(n):
        base = L.FUNCTIONS + i * L.FUNCTION_SIZE
        at = L.PUMP_STATES + i * L.FUNCTION_STATES
        x, pa, pb = state[at + L.POSITION], state[at + L.PRESSURE_A], state[at + L.PRESSURE_B]
        area_a, area_b = values[base + L.AREA_A], values[base + L.AREA_B]
        volume_a, volume_b = values[base + L.VOLUME_A], values[base + L.VOLUME_B]
        if values[base + L.KIND] == L.CYLINDER:
            stroke = values[base + L.STROKE]
            volume_a += area_a * smaller(larger(x, 0.0), stroke)
            volume_b += area_b * (stroke - smaller(larger(x, 0.0), stroke))
        mass = flows[L.PUMP_FLOWS + i * L.FUNCTION_FLOWS + L.MOVED_MASS]
        opening = larger(abs(state[at + L.SPOOL]), abs(symmetric_clip(commands[i], 1.0)))
        rated = math.sqrt(math.sqrt(values[base + L.DP_RATED] ** 2 + dp_lam * dp_lam))
        inflow = larger(values[base + L.FLOW_A], values[base + L.FLOW_B]) * opening / rated
        edge = orifice_conductance(inflow, smaller(abs(ps - pa), abs(ps - pb)), dp_lam)
        edge += orifice_conductance(larger(values[base + L.OUT_A], values[base + L.OUT_B]) * opening,
                                    smaller(abs(pa), abs(pb)), dp_lam)
        metering += beta / values[L.PUMP + L.PUMP_VOLUME] * orifice_conductance(
            inflow, smaller(abs(ps - pa), abs(ps - pb)), dp_lam)
        valves = values[base + L.PORT_RELIEF_GAIN] + values[base + L.MAKEUP_GAIN] + 2.0 * values[base + L.LEAKAGE]
        chamber = beta / smaller(volume_a, volume_b) * (edge + valves)
        omega = math.sqrt(beta * (area_a * area_a / volume_a + area_b * area_b / volume_b) / mass)
        lag = values[base + L.SPOOL_LAG]
        rate = omega + values[base + L.DAMPING] / mass + chamber + (1.0 / lag if lag > 0.0 else 0.0)
        worst = larger(worst, rate)
    pump = L.PUMP
    supply_volume = values[pump + L.PUMP_VOLUME]
    stiffness = beta / supply_volume
    flow = values[pump + L.PUMP_DISPLACEMENT] * values[pump + L.PUMP_SPEED]
    valves = values[pump + L.PUMP_RELIEF_GAIN] + values[pump + L.PUMP_LEAKAGE] + values[pump + L.PUMP_UNLOAD_GAIN]
    loop = 0.0
    if values[pump + L.PUMP_KIND] == L.LOAD_SENSING:
        lag = values[pump + L.PUMP_SWASH_LAG]
        loop = (math.sqrt(stiffness * flow * values[pump + L.PUMP_GAIN] / (values[pump + L.PUMP_MARGIN] * lag))
                + 1.0 / lag + 1.0 / values[pump + L.PUMP_INTEGRAL_TIME])
    return worst + stiffness * valves + metering + loop


#: |bound| h of one RK4 substep near a switch: the bound of :func:`spectral_radius` is 2 to 6 times the
#: largest |eigenvalue| (at most 0.53 of it along moving runs), so every mode keeps |lambda| h <= 0.8,
#: well inside RK4's stability (2.78 on the real axis); the Radau checks hold at it with margin.
BOUND_H = 1.5


#: |bound| h where no switch is near (:func:`near_a_switch`): every mode keeps |lambda| h <= 2.1, where
#: RK4 damps by 0.68 at worst (its stability region holds the left half-disc of radius 2.6); away from
#: the switches the Radau checks hold at it as at :data:`BOUND_H`.
BOUND_H_SMOOTH = 4.0
#: Pump pressure less than this above the LS pressure [Pa]: the flow-sharing compensators near closing.
SWITCH_BAND = 5e5
#: Opening [fraction of ``ls_threshold``] below which a section's LS port counts as shut.
LS_SHUT = 0.02


@jitable
def near_a_switch(state: np.ndarray, commands: np.ndarray, values: np.ndarray, flows: np.ndarray) -> bool:
    """Whether the interval from ``state`` may pass one of the model's fast switches, where RK4 needs
    the finer substeps of :data:`BOUND_H`: a section's LS port partly open, or shut with the section
    commanded open; or, with a post-compensated section open, the pump's pressure within
    :data:`SWITCH_BAND` of the LS pressure (the flow-sharing compensators about to close on the
    laminar slope of their orifices). ``flows`` must be those :func:`evaluate` gave at ``state``."""
    shut = LS_SHUT * values[L.LS_THRESHOLD]
    sharing = False
    for i in range(int(values[L.N_FUNCTIONS])):
        s = abs(spool_opening(state, commands, values, i)[0])
        if shut < s < values[L.LS_THRESHOLD] or (s <= shut and abs(commands[i]) > shut):
            return True
        sharing = sharing or (s > shut and values[L.FUNCTIONS + i * L.FUNCTION_SIZE + L.POST] > 0.5)
    return sharing and state[L.PUMP_PRESSURE] - flows[L.LS_PRESSURE] < SWITCH_BAND


@jitable
def advance_held(state: np.ndarray, commands: np.ndarray, values: np.ndarray, dt: float, x: np.ndarray,
                 flows_out: np.ndarray, sensors_out: np.ndarray) -> tuple[int, bool]:
    """One held-command interval of ``dt`` [s]: RK4 substeps from the spectral bound, end stops after
    each, ideal spools set to their command at the end.

    Fills ``x`` with the new state and ``flows_out``, ``sensors_out`` with the flow and sensor arrays
    there (:func:`observe`, with ``commands``); returns ``(substeps, touched)``: the substep count and
    whether a cylinder reached an end stop. (Arrays handed in cost a call far less than arrays
    handed back, about 0.1 against 1.5 us each.)
    """
    size = state_size(values)
    rates = np.empty(size)
    flows = np.empty(flow_size(values))
    evaluate(state, commands, values, rates, flows)
    h_bound = BOUND_H if near_a_switch(state, commands, values, flows) else BOUND_H_SMOOTH
    steps = substeps_for(spectral_radius(state, commands, values, flows) * (RK4_LAMBDA_H / h_bound), dt)
    h = dt / steps
    x[:] = state
    stage = np.empty(size)
    k2 = np.empty(size)
    k3 = np.empty(size)
    k4 = np.empty(size)
    touched = False
    n = int(values[L.N_FUNCTIONS])
    for step in range(steps):
        # the linkage's loads held through the substep's stages: positions move a few um in it
        loads = machine_loads(x, values)
        if step > 0:
            evaluate_loaded(x, commands, values, loads, rates, flows)
        for j in range(size):
            stage[j] = x[j] + 0.5 * h * rates[j]
        evaluate_loaded(stage, commands, values, loads, k2, flows)
        for j in range(size):
            stage[j] = x[j] + 0.5 * h * k2[j]
        evaluate_loaded(stage, commands, values, loads, k3, flows)
        for j in range(size):
            stage[j] = x[j] + h * k3[j]
        evaluate_loaded(stage, commands, values, loads, k4, flows)
        for j in range(size):
            x[j] = x[j] + h / 6.0 * (rates[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        for i in range(n):
            base = L.FUNCTIONS + i * L.FUNCTION_SIZE
            if values[base + L.KIND] == L.CYLINDER:
                at = L.PUMP_STATES + i * L.FUNCTION_STATES
                x[at + L.POSITION], x[at + L.RATE], hit = stop_at_ends(x[at + L.POSITION], x[at + L.RATE], 0.0,
                                                                       values[base + L.STROKE])
                touched = touched or hit
    for i in range(n):
        if values[L.FUNCTIONS + i * L.FUNCTION_SIZE + L.SPOOL_LAG] == 0.0:
            x[L.PUMP_STATES + i * L.FUNCTION_STATES + L.SPOOL] = symmetric_clip(commands[i], 1.0)
    observe(x, commands, values, flows_out, sensors_out)
    return steps, touched


@jitable
def observe(state: np.ndarray, commands: np.ndarray, values: np.ndarray, flows: np.ndarray,
            sensors: np.ndarray) -> None:
    """Fill ``flows`` (:func:`evaluate`) and ``sensors`` (:func:`~.readings.fill_sensors`) at ``state``."""
    evaluate(state, commands, values, np.empty(state_size(values)), flows)
    fill_sensors(state, commands, values, flows, sensors)


#: :func:`advance_held`, compiled where numba is available (see :mod:`hydrahil.jit`).
ADVANCE_HELD = Kernel(advance_held, "(float64[::1], float64[::1], float64[::1], float64, float64[::1], "
                                    "float64[::1], float64[::1])")
#: The same, typed for its array arguments (a :class:`~hydrahil.jit.Kernel` declares floats and tuples).
advance_compiled: Callable[..., tuple[int, bool]] = ADVANCE_HELD

def advance_intervals(state: np.ndarray, commands: np.ndarray, values: np.ndarray, dts: np.ndarray,
                      x: np.ndarray, flows_out: np.ndarray, sensors_out: np.ndarray) -> tuple[int, bool, int]:
    """:func:`advance_held` over each interval of ``dts`` [s] in turn, the commands held throughout.

    The same arithmetic as one call per interval, so the same states bit for bit; it stops
    after the first interval that leaves a state not finite. Fills ``x``, ``flows_out`` and
    ``sensors_out`` as :func:`advance_held` does for the last interval run; returns
    ``(substeps, touched, done)``: those of the last interval and how many ran.
    """
    start = state.copy()
    steps, touched, done = 0, False, 0
    for k in range(len(dts)):
        steps, touched = advance_held(start, commands, values, dts[k], x, flows_out, sensors_out)
        done = k + 1
        for j in range(len(x)):
            if not math.isfinite(x[j]):
                return steps, touched, done
        start[:] = x
    return steps, touched, done


#: :func:`advance_intervals`, compiled where numba is available: lockstep's held 1 ms ticks in one call.
ADVANCE_INTERVALS = Kernel(advance_intervals, "(float64[::1], float64[::1], float64[::1], float64[::1], "
                                              "float64[::1], float64[::1], float64[::1])")
advance_intervals_compiled: Callable[..., tuple[int, bool, int]] = ADVANCE_INTERVALS

def advance_trajectory(state: np.ndarray, commands: np.ndarray, values: np.ndarray, dts: np.ndarray,
                       xs: np.ndarray, flows_out: np.ndarray, sensors_out: np.ndarray, substeps: np.ndarray,
                       touched: np.ndarray) -> int:
    """:func:`advance_intervals` keeping every interval's result: row k of ``xs``, ``flows_out`` and
    ``sensors_out`` after interval k of ``dts`` [s], its substeps and end-stop flag (1.0 when touched)
    in ``substeps[k]`` and ``touched[k]``.

    The same arithmetic as :func:`advance_held` interval by interval, so each row is the state
    one call per interval leaves, bit for bit; it stops at the first interval that leaves a
    state not finite. Returns how many rows hold finite states.
    """
    start = state.copy()
    for k in range(len(dts)):
        steps, hit = advance_held(start, commands, values, dts[k], xs[k], flows_out[k], sensors_out[k])
        substeps[k] = steps
        touched[k] = 1.0 if hit else 0.0
        for j in range(xs.shape[1]):
            if not math.isfinite(xs[k, j]):
                return k
        start[:] = xs[k]
    return len(dts)


#: :func:`advance_trajectory`, compiled where numba is available: lockstep's coming 1 ms ticks ahead.
ADVANCE_TRAJECTORY = Kernel(advance_trajectory, "(float64[::1], float64[::1], float64[::1], float64[::1], "
                                                "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], "
                                                "float64[::1])")
advance_trajectory_compiled: Callable[..., int] = ADVANCE_TRAJECTORY

#: :func:`observe`, compiled where numba is available.
OBSERVE = Kernel(observe, "(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1])")
observe_compiled: Callable[..., None] = OBSERVE


#: :func:`evaluate`, compiled where numba is available.
EVALUATE = Kernel(evaluate, "(float64[::1], float64[::1], float64[::1], float64[::1], float64[::1])")
evaluate_compiled: Callable[..., None] = EVALUATE


def evaluated(state: np.ndarray | list[float], commands: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(rates, flows)`` of :func:`evaluate` at ``state`` with ``commands``, as new arrays."""
    rates = np.empty(state_size(values))
    flows = np.empty(flow_size(values))
    evaluate_compiled(np.ascontiguousarray(state, dtype=float), np.ascontiguousarray(commands, dtype=float), values, rates,
             flows)
    return rates, flows
