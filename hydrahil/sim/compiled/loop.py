"""The lockstep loop of :func:`hydrahil.lockstep_run.run_lockstep` for a plant node and a
controller node on the modelled link, as one compiled function.

The plant (:attr:`NodeTables.plant_kind`) is the valve cylinder, the EHA or the pump
cylinder; its held interval is its module's own ``advance_held``
(:func:`hydrahil.plants.valve_cylinder.advance_held`, :func:`hydrahil.plants.eha.advance_held`,
:func:`hydrahil.plants.pump_cylinder.advance_held`), the EHA's and the pump cylinder's sensor
readings their ``readings``, the pump cylinder's held speed command its
:func:`~hydrahil.plants.pump_cylinder.held_speed`. The nodes' ticks
(:meth:`PlantNode.on_tick`, :meth:`ControllerNode.on_tick`, their ``on_frame``) are written
here in the same order with the same arithmetic.
"""
from __future__ import annotations

import math
import threading
import warnings
from typing import NamedTuple

import numpy as np

from hydrahil.jit import jit_enabled, jitable
from hydrahil.matrix.e2e import REJECTED_COUNT_LIMIT, SHORT_COUNT_LIMIT, V_CRC, V_REPEATED
from hydrahil.matrix.e2e_profiles import counter_modulo
from hydrahil.plants import eha, pump_cylinder
from hydrahil.plants.valve_cylinder import advance_held
from hydrahil.sim.compiled.ccall import register_calls
from hydrahil.sim.compiled.codec import (
    C_OVERRUNS,
    C_REJ_COUNTER,
    C_REJ_CRC,
    C_REJ_LENGTH,
    CONTROLLER_SIGNALS,
    CONTROLLER_STATE,
    F_ENDSTOP,
    F_NONFINITE,
    F_OVERRUN,
    F_TIMEOUT,
    MOTOR_CURRENT,
    MOTOR_SPEED,
    P_OVERRUNS,
    P_REJ_COUNTER,
    P_REJ_CRC,
    P_REJ_LENGTH,
    PA,
    PB,
    PL,
    PLANT_SIGNALS,
    PLANT_STATE,
    SPOOL,
    STALE_SENSORS,
    CodecTables,
    V,
    X,
    decode,
    encode,
)
from hydrahil.sim.compiled.e2e import AFTER_GAP, LAST, E2ETables, check
from hydrahil.sim.compiled.fmu_plant import FmuCalls, fmu_hold, fmu_step
from hydrahil.sim.compiled.laws import LawScratch, LawTables, control
from hydrahil.sim.compiled.link import (
    BAIL,
    CORRUPTED,
    DROPPED,
    N_ARR,
    N_TX,
    NOW,
    OVERFLOW,
    LinkScratch,
    LinkSettings,
    WireTables,
    first,
    next_event,
    run_bus,
    submit,
)

jitable(advance_held)  # the valve cylinder's held interval, called from the loop
jitable(eha.advance_held)  # the EHA's
jitable(pump_cylinder.advance_held)  # the pump cylinder's

#: Plants of the loop (:attr:`NodeTables.plant_kind`): the drives' own, and an FMU
#: (:mod:`.fmu_plant`) in the valve cylinder's place.
PLANT_VALVE_CYLINDER, PLANT_EHA, PLANT_PUMP_CYLINDER, PLANT_FMU = 0, 1, 2, 3

# plant states (PlantState), controller states (ControllerState)
_P_INIT, _P_RUNNING, _P_FAIL_SAFE, _P_FAULT = 0, 1, 2, 3
#: The plant node's FAULT state (an FMU that failed), as ``out[OUT_PLANT_STATE]`` gives it.
PLANT_STATE_FAULT = _P_FAULT
_C_INIT, _C_RUNNING, _C_STALE = 0, 1, 2
# outcome codes of the compiled loop
DONE, BAILED = 0, 1
# entries of the ``out`` counters
OUT_OUTCOME, OUT_PLANT_STATE, OUT_FAIL_SAFE, OUT_DROPPED, OUT_CORRUPTED, OUT_OVERFLOW, OUT_TX, OUT_STEPS, \
    OUT_CONTROLLER_STATE, OUT_STALE, OUT_PLANT_TICKS, OUT_CONTROLLER_TICKS, OUT_FMU_STEPS, OUT_FMU_OVERRUNS = range(14)
#: Entries of the ``out`` counters.
N_OUT = 14

_engine_lock = threading.Lock()
_engine = None


class NodeTables(NamedTuple):
    """The plant, the two nodes' timing and messages. Message order: the plant's ``n_sensors``
    sensor messages, its status, the controller's ``n_commands`` command messages, its status."""

    plant_kind: int           # PLANT_VALVE_CYLINDER, PLANT_EHA, PLANT_PUMP_CYLINDER or PLANT_FMU
    command_slot: int         # the command's slot of the controller's value vector (COMMAND, VOLTAGE or
                              # SPEED_COMMAND)
    msg_every: np.ndarray     # (n,) send every so many ticks of the sender
    n_sensors: int
    n_commands: int
    plant_period: float       # [s]
    timeout_ticks: int        # plant ticks without a command before fail-safe
    controller_period: float  # [s]
    event_trigger: bool       # the law runs on each complete sensor set (else on the controller's tick)
    stale_after_s: float      # [s] without a complete sensor set before the controller goes stale


class PlantStart(NamedTuple):
    """The plant of one run: its parameters' kernel values (``params.kernel_values``) in the
    record of its kind, zeros in the other, and its state."""

    values: tuple       # (17,) the valve cylinder's or the EHA's
    pump_values: tuple  # (26,) the pump cylinder's
    state: np.ndarray   # at t = 0: valve cylinder (5,) x [m], v [m/s], p1 [Pa], p2 [Pa], xv [m];
                        # EHA (4,) x [m], v [m/s], p_l [Pa], xv [m];
                        # pump cylinder (5,) x [m], v [m/s], p1 [Pa], p2 [Pa], w [rad/s]


class Outputs(NamedTuple):
    """What a run writes."""

    trace: np.ndarray     # (rows, 4) the controller's law steps (t, r, x, command)
    tx_times: np.ndarray  # (frames, 2) start and end of every frame on the wire [s]
    out: np.ndarray       # (N_OUT,) counters, OUT_*


class NodeScratch(NamedTuple):
    """The nodes' working arrays (:func:`node_scratch`)."""

    counters: np.ndarray    # (n,) alive counter per message
    rx_state: np.ndarray    # (n, 7) E2E receiver state per message (columns of .e2e)
    rx_heard: np.ndarray    # (n,) last receive time per message [s] (nan: never)
    pv: np.ndarray          # the plant's value vector (PLANT_SIGNALS)
    p_rejected: np.ndarray  # (3,) the plant's rejections: CRC, counter, length
    prx: np.ndarray         # the plant's decoded command (CONTROLLER_SIGNALS)
    cv: np.ndarray          # the controller's value vector (CONTROLLER_SIGNALS)
    crx: np.ndarray         # the controller's decoded sensors (PLANT_SIGNALS)
    c_rejected: np.ndarray  # (3,) the controller's rejections
    law: LawScratch         # the law's state


def node_scratch(n_messages: int, law: LawScratch) -> NodeScratch:
    """Fresh working arrays of the nodes for ``n_messages`` messages, with the law's ``law``."""
    rx_state = np.zeros((n_messages, 7), dtype=np.int64)
    rx_state[:, LAST] = -1
    return NodeScratch(np.zeros(n_messages, dtype=np.int64), rx_state, np.full(n_messages, math.nan),
                       np.zeros(len(PLANT_SIGNALS)), np.zeros(3, dtype=np.int64), np.zeros(len(CONTROLLER_SIGNALS)),
                       np.zeros(len(CONTROLLER_SIGNALS)), np.zeros(len(PLANT_SIGNALS)), np.zeros(3, dtype=np.int64),
                       law)


@jitable(inline=True)
def _emit(node: int, m: int, values: np.ndarray, now: float, counters: np.ndarray, s: LinkScratch, codec: CodecTables,
          wire: WireTables, link: LinkSettings) -> bool:
    """:meth:`Node.emit` of message ``m`` from ``values`` at ``now`` [s]: count, encode, protect,
    submit; False for a payload the loop does not encode."""
    counter = (counters[m] + 1) % counter_modulo(codec.msg_profile[m])
    payload, ok = encode(m, values, counter, codec)
    if not ok:
        return False
    counters[m] = counter
    submit(node, m, payload, now, s, wire, link, codec.msg_length)
    return True


def run_engine(duration: float, codec: CodecTables, e2e: E2ETables, wire: WireTables, nodes: NodeTables,
               law: LawTables, plant: PlantStart, link: LinkSettings, outputs: Outputs, s: LinkScratch,
               w: NodeScratch, fmu: FmuCalls) -> None:
    """The lockstep run of :func:`hydrahil.lockstep_run.run_lockstep` for a plant node and a
    controller node of the valve cylinder, the EHA or the pump cylinder on a
    :class:`~hydrahil.bus.link.CanLink`, in one loop, for ``duration`` [s].

    Writes the controller's law steps ``(t, r, x, command)`` into ``outputs.trace``, the wire
    time of every frame into ``outputs.tx_times`` and the counters into ``outputs.out``
    (``OUT_*``); ``out[OUT_OUTCOME]`` is ``BAILED`` where the run left what this loop models
    (then the node engine runs it). ``s`` and ``w`` are the working arrays of
    :func:`~hydrahil.sim.compiled.link.link_scratch` and :func:`node_scratch`: the loop
    allocates nothing, so it compiles without numba's reference counting (an atomic
    operation per array per call). ``fmu``: the FMU plant's calls and buffers
    (:func:`~hydrahil.sim.compiled.fmu_plant.fmu_calls`; unused by the native plants). Where
    the FMU fails (a call's status, a request to terminate, an output not finite) the plant
    node enters FAULT as :class:`~hydrahil.nodes.plant_engine.PlantEngine` freezes it: no
    sensor frames, no command taken, ``FaultNonFinite`` in its status frames.
    """
    trace, tx_times, out = outputs.trace, outputs.tx_times, outputs.out
    li, lf, arr_f, arr_i = s.li, s.lf, s.arr_f, s.arr_i
    counters, rx_state, rx_heard, pv, p_rejected = w.counters, w.rx_state, w.rx_heard, w.pv, w.p_rejected
    prx, cv, crx, c_rejected, law_state = w.prx, w.cv, w.crx, w.c_rejected, w.law
    msg_length, msg_data_id, msg_profile, msg_data_id_mode, crc_tables = codec.msg_length, codec.msg_data_id, \
        codec.msg_profile, codec.msg_data_id_mode, codec.crc_tables
    msg_every, n_sensors, n_commands = nodes.msg_every, nodes.n_sensors, nodes.n_commands
    plant_period, controller_period = nodes.plant_period, nodes.controller_period
    event_trigger, timeout_ticks, stale_after_s = nodes.event_trigger, nodes.timeout_ticks, nodes.stale_after_s
    is_eha, is_pump, command_slot = nodes.plant_kind == PLANT_EHA, nodes.plant_kind == PLANT_PUMP_CYLINDER, \
        nodes.command_slot
    is_fmu = nodes.plant_kind == PLANT_FMU
    n_messages = len(msg_length)
    plant_status = n_sensors
    controller_status = n_messages - 1
    # plant node
    plant_values, pump_values = plant.values, plant.pump_values
    # the EHA: p1 its load pressure, p2 unused, xv_cmd its valve voltage [V];
    # the pump cylinder: xv its shaft speed, xv_cmd its speed command [rad/s]
    x, v, p1, xv = plant.state[0], plant.state[1], plant.state[2], plant.state[len(plant.state) - 1]
    p2 = 0.0 if is_eha else plant.state[3]
    xv_max, tau_v = plant_values[13], plant_values[14]
    xv_cmd = 0.0
    end_stop = False
    p_state = _P_INIT
    p_last_tick = 0.0
    p_ticks = 0
    pending = False
    pending_command = 0.0
    ticks_since_command = 0
    fail_safe_entries = 0
    fail_safe_reported = 0
    timeout_flag = 0
    non_finite_flag = 0
    fmu_t = fmu.time[0]
    fmu_steps = 0
    fmu_overruns = 0
    # controller node
    c_state = _C_INIT
    c_ticks = 0
    fresh = 0
    all_sensors = (1 << n_sensors) - 1
    last_valid_set = 0.0
    t_ref0 = math.nan
    stale_entries = 0
    n_trace = 0
    # the lockstep loop
    p_next = plant_period
    c_next = controller_period
    end = duration + 1e-12
    while True:
        t_tick = c_next if c_next < p_next else p_next
        t_until = t_tick if t_tick < end else end
        # -- CanLink.deliver_through(t_until): events in time order, arrivals handed over at once
        while True:
            t_event = next_event(s)
            if t_event > t_until:
                break
            if t_event < lf[NOW]:
                t_event = lf[NOW]
            lf[NOW] = t_event
            run_bus(t_event, s, wire, link, msg_length, tx_times)
            if li[BAIL]:
                out[OUT_OUTCOME] = BAILED
                return
            while li[N_ARR]:
                head = first(li[N_ARR], arr_f, arr_i)
                now = arr_f[head, 0]
                if now > t_event:
                    break
                receiver, m, payload, intact = arr_i[head, 1], arr_i[head, 2], arr_i[head, 3], arr_i[head, 4]
                last = li[N_ARR] - 1
                arr_f[head, 0] = arr_f[last, 0]
                for c in range(5):
                    arr_i[head, c] = arr_i[last, c]
                li[N_ARR] = last
                verdict = check(m, payload, intact != 0, now, rx_state, rx_heard, msg_length, msg_data_id, msg_profile,
                                msg_data_id_mode, crc_tables, e2e)
                rejected = p_rejected if receiver == 0 else c_rejected
                if verdict == V_CRC:
                    rejected[0] += 1
                    continue
                if verdict >= V_REPEATED:
                    rejected[1] += 1
                    continue
                if receiver == 0:  # PlantNode.on_frame: the newest valid command, held from the next tick
                    decode(m, payload, prx, codec)
                    pending = True
                    pending_command = prx[command_slot]
                    continue
                # ControllerNode.on_frame
                decode(m, payload, crx, codec)
                fresh |= 1 << m
                if fresh != all_sensors:
                    continue
                fresh = 0
                last_valid_set = now
                if math.isnan(t_ref0):
                    t_ref0 = now
                c_state = _C_RUNNING
                if not event_trigger:
                    continue
                if n_trace >= len(trace):
                    out[OUT_OUTCOME] = BAILED
                    return
                cv[command_slot] = control(now - t_ref0, crx, law_state, law, trace, n_trace)
                n_trace += 1
                for mc in range(n_sensors + 1, n_sensors + 1 + n_commands):
                    if not _emit(1, mc, cv, now, counters, s, codec, wire, link):
                        out[OUT_OUTCOME] = BAILED
                        return
            if li[BAIL]:
                out[OUT_OUTCOME] = BAILED
                return
        if t_tick > end:
            break
        now = t_tick
        if p_next == t_tick:  # -- PlantNode.on_tick
            if is_fmu and now >= p_last_tick:  # PlantEngine.advance_to, FmuPlant.advance
                if p_state != _P_FAULT:
                    dt = now - p_last_tick
                    ok, spent = fmu_step(fmu, fmu_t, dt)
                    fmu.durations[fmu_steps] = spent
                    fmu_steps += 1
                    if spent > dt > 0.0:
                        fmu_overruns += 1
                    if ok:
                        fmu_t += dt
                    else:  # PlantEngine.fault: frozen, the command inputs left as they are
                        p_state = _P_FAULT
                        non_finite_flag = 1
                p_last_tick = now
            elif now >= p_last_tick:
                for value in (x, v, p1, p2, xv):
                    if not math.isfinite(value):
                        out[OUT_OUTCOME] = BAILED
                        return
                if is_eha:
                    x, v, p1, xv, _, end_stop = eha.advance_held(x, v, p1, xv, xv_cmd, plant_values,
                                                                 now - p_last_tick)
                elif is_pump:
                    x, v, p1, p2, xv, _, end_stop = pump_cylinder.advance_held(x, v, p1, p2, xv, xv_cmd, pump_values,
                                                                               now - p_last_tick)
                else:
                    x, v, p1, p2, xv, _, end_stop = advance_held(x, v, p1, p2, xv, xv_cmd, plant_values,
                                                                 now - p_last_tick)
                for value in (x, v, p1, p2, xv):
                    if not math.isfinite(value):
                        out[OUT_OUTCOME] = BAILED
                        return
                p_last_tick = now
            if is_fmu:  # FmuPlant.sensors
                for k in range(len(fmu.output_slots)):
                    pv[fmu.output_slots[k]] = fmu.output_values[k] * fmu.output_factors[k]
            elif is_eha:
                pv[X], pv[V], pv[PL], pv[SPOOL] = eha.readings(x, v, p1, xv, plant_values)
            elif is_pump:
                pv[X], pv[V], pv[PA], pv[PB], pv[MOTOR_SPEED], pv[MOTOR_CURRENT] = pump_cylinder.readings(
                    x, v, p1, p2, xv, xv_cmd, pump_values)
            else:
                pv[X] = x
                pv[V] = v
                pv[PA] = p1 * 1e-5
                pv[PB] = p2 * 1e-5
                spool = xv
                if tau_v == 0.0:
                    spool = xv_cmd if xv_cmd >= -xv_max else -xv_max
                    spool = spool if spool <= xv_max else xv_max
                pv[SPOOL] = 100.0 * spool / xv_max
            for m in range(n_sensors):
                if p_ticks % msg_every[m] == 0 and p_state != _P_FAULT:
                    if not _emit(0, m, pv, now, counters, s, codec, wire, link):
                        out[OUT_OUTCOME] = BAILED
                        return
            # PlantNode._take_command
            if pending and p_state == _P_FAULT:  # the FMU failed: the command is dropped
                pending = False
                ticks_since_command = 0
            elif pending:
                command = pending_command
                if is_fmu:  # FmuPlant.apply_command
                    if not fmu_hold(fmu, command):
                        out[OUT_OUTCOME] = BAILED
                        return
                elif is_eha:  # VoltageDrivenPlant.apply_command: the voltage held as sent
                    xv_cmd = command
                elif is_pump:  # PumpCylinderPlant.apply_command
                    xv_cmd = pump_cylinder.held_speed(command, pump_values)
                else:
                    if command < -100.0 or command > 100.0:
                        command = command if command >= -100.0 else -100.0
                        command = command if command <= 100.0 else 100.0
                    xv_cmd = command / 100.0 * xv_max
                p_state = _P_RUNNING
                timeout_flag = 0
                pending = False
                ticks_since_command = 0
            else:
                ticks_since_command += 1
                if ticks_since_command >= timeout_ticks and p_state == _P_RUNNING:
                    xv_cmd = 0.0
                    if is_fmu and not fmu_hold(fmu, 0.0):  # FmuPlant.fail_safe
                        out[OUT_OUTCOME] = BAILED
                        return
                    p_state = _P_FAIL_SAFE
                    timeout_flag = 1
                    fail_safe_entries += 1
                    for mr in range(n_sensors + 1, n_sensors + 1 + n_commands):  # inbox.reset_counters()
                        rx_state[mr, AFTER_GAP] = 1
            if p_ticks % msg_every[plant_status] == 0:
                pv[PLANT_STATE] = p_state
                pv[F_TIMEOUT] = 1 if (timeout_flag or fail_safe_entries > fail_safe_reported) else 0
                fail_safe_reported = fail_safe_entries
                pv[F_NONFINITE] = non_finite_flag
                pv[F_OVERRUN] = 0
                pv[F_ENDSTOP] = 1 if end_stop else 0
                pv[P_REJ_CRC] = min(p_rejected[0], REJECTED_COUNT_LIMIT)
                pv[P_REJ_COUNTER] = min(p_rejected[1], REJECTED_COUNT_LIMIT)
                pv[P_REJ_LENGTH] = min(p_rejected[2], SHORT_COUNT_LIMIT)
                pv[P_OVERRUNS] = 0
                if not _emit(0, plant_status, pv, now, counters, s, codec, wire, link):
                    out[OUT_OUTCOME] = BAILED
                    return
            p_ticks += 1
            p_next = plant_period + p_ticks * plant_period
        if c_next == t_tick:  # -- ControllerNode.on_tick
            if c_state == _C_RUNNING and now - last_valid_set > stale_after_s:
                c_state = _C_STALE
                stale_entries += 1
                for mr in range(n_sensors):
                    rx_state[mr, AFTER_GAP] = 1
            send_zero = c_state != _C_RUNNING
            if c_state == _C_RUNNING and not event_trigger:
                if n_trace >= len(trace):
                    out[OUT_OUTCOME] = BAILED
                    return
                cv[command_slot] = control(now - t_ref0, crx, law_state, law, trace, n_trace)
                n_trace += 1
            elif send_zero:
                cv[command_slot] = 0.0
            if send_zero or (not event_trigger and c_state == _C_RUNNING):
                for mc in range(n_sensors + 1, n_sensors + 1 + n_commands):
                    if not _emit(1, mc, cv, now, counters, s, codec, wire, link):
                        out[OUT_OUTCOME] = BAILED
                        return
            if c_ticks % msg_every[controller_status] == 0:
                cv[CONTROLLER_STATE] = c_state
                cv[STALE_SENSORS] = 1 if c_state == _C_STALE else 0
                cv[C_REJ_CRC] = min(c_rejected[0], REJECTED_COUNT_LIMIT)
                cv[C_REJ_COUNTER] = min(c_rejected[1], REJECTED_COUNT_LIMIT)
                cv[C_REJ_LENGTH] = min(c_rejected[2], SHORT_COUNT_LIMIT)
                cv[C_OVERRUNS] = 0
                if not _emit(1, controller_status, cv, now, counters, s, codec, wire, link):
                    out[OUT_OUTCOME] = BAILED
                    return
            c_ticks += 1
            c_next = controller_period + c_ticks * controller_period
        if li[BAIL]:
            out[OUT_OUTCOME] = BAILED
            return
    out[OUT_OUTCOME] = DONE
    out[OUT_PLANT_STATE] = p_state
    out[OUT_FAIL_SAFE] = fail_safe_entries
    out[OUT_DROPPED] = li[DROPPED]
    out[OUT_CORRUPTED] = li[CORRUPTED]
    out[OUT_OVERFLOW] = li[OVERFLOW]
    out[OUT_TX] = li[N_TX]
    out[OUT_STEPS] = n_trace
    out[OUT_CONTROLLER_STATE] = c_state
    out[OUT_STALE] = stale_entries
    out[OUT_PLANT_TICKS] = p_ticks
    out[OUT_CONTROLLER_TICKS] = c_ticks
    out[OUT_FMU_STEPS] = fmu_steps
    out[OUT_FMU_OVERRUNS] = fmu_overruns
    fmu.time[0] = fmu_t


def engine():
    """The compiled :func:`run_engine`, or None (numba missing, ``HYDRAHIL_JIT=0``, or it failed)."""
    global _engine
    with _engine_lock:
        if not jit_enabled():
            return None
        if _engine is None:
            from hydrahil import jit
            # numba's inliner notes scopes it renamed while inlining the helpers (the results are
            # the node engine's to the bit, tests/sim/test_compiled_lockstep.py); not the user's concern
            try:
                from numba.core.errors import NumbaIRAssumptionWarning
                warnings.filterwarnings("ignore", message=r"variable '.*' is not in scope",
                                        category=NumbaIRAssumptionWarning)
                register_calls()
                _engine = jit._compile(run_engine, None, _nrt=False)
            except Exception as exc:  # ImportError, numba's typing and lowering errors
                give_up(exc)
        return _engine or None


def give_up(exc: Exception) -> None:
    """The compiled loop failed to compile: one warning, and every later run on the nodes."""
    global _engine
    from hydrahil import jit
    _engine = False
    jit._warn(f"{type(exc).__name__} in the compiled lockstep loop")
