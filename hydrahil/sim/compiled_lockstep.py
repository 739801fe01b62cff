"""The chapter-1 lockstep run as one compiled loop: the same frames, bits and numbers, machine code.

:func:`hydrahil.study.run_in_lockstep` runs nodes, codec, E2E and the modelled link as
Python objects, one ``can.Message`` per frame: about 50 us per simulated ms. For the
runs sweeps, studies and gain searches make most - the valve cylinder and its default law
(:class:`~hydrahil.controllers.robust_pi.RobustPI`) or the book's printed one
(:class:`~hydrahil.controllers.robust_pi.RobustPIPrinted`) on its native matrix, a step or
multistep reference, no injected faults - :func:`run_compiled` does the same run in
one numba call: the plant node's tick (integrate, sample, quantise, protect, send,
take the newest valid command, watchdog, status frame), the controller node's (E2E
check, decode, law on each complete sensor set or on its cycle, staleness, zero
commands, status frame) and the link's discrete-event schedule (frame bits with the
stuff bits the payload causes, arbitration by ID, transmit queues of bounded depth,
latency, jitter, drops and single-bit corruptions from the same seeded draws).

It is a second implementation of the same model, written in the same order with the
same arithmetic, so its numbers are the node engine's bit for bit:
``tests/test_compiled_lockstep.py`` compares the two on the grid, on overloaded slow
links, with drops, corruption and jitter, and on the controller's own cycle. Whatever
the compiled loop does not model (another drive, law, matrix or reference, faults,
a topology, a diverging plant, numba missing or ``HYDRAHIL_JIT=0``) runs on the node
engine, which stays the reference: :func:`compiled_plan` says why a spec does not
qualify.
"""
from __future__ import annotations

import copy
import math
import threading
import time
import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hydrahil.jit import jit_enabled, jitable, larger, smaller
from hydrahil.plants.valve_cylinder import advance_held

jitable(advance_held)  # the valve cylinder's held interval, called from the loop

#: Signals of the plant's value vector, in slot order: sensors, then its status frame.
PLANT_SIGNALS = ("PistonPosition", "PistonVelocity", "PressureA", "PressureB", "SpoolPosition",
                 "PlantState", "FaultCommandTimeout", "FaultNonFinite", "FaultOverrun", "FaultEndStop",
                 "RejectedCrc", "RejectedCounter", "RejectedLength", "Overruns")
#: Signals of the controller's value vector: its command, then its status frame.
CONTROLLER_SIGNALS = ("ValveCommand", "ControllerState", "StaleSensors", "RejectedCrc", "RejectedCounter",
                      "RejectedLength", "Overruns")
E2E_SIGNALS = ("E2E_CRC", "E2E_Counter")
#: Pending frames the compiled link keeps at once (submitted, queued per node, arriving);
#: a run that needs more is left to the node engine.
CAPACITY = 256
# conversion kinds of a field
_IDENTITY, _LINEAR = 0, 1
# outcome codes of the compiled loop
DONE, BAILED = 0, 1

_engine_lock = threading.Lock()
_engine = None
_plans: dict = {}


# -- per-frame pieces (plain Python in the subset numba compiles) ------------------------------


#: Laws of the loop (``law_kind``).
LAW_ROBUST_PI, LAW_PRINTED = 0, 1


@jitable(inline=True)
def _crc8_profile2(payload: int, length: int, data_id: int, table) -> int:
    """E2E profile-2 CRC of the ``length``-byte little-endian ``payload`` (byte 0 ignored)."""
    crc = 0xFF
    for index in range(1, length):
        crc = table[crc ^ ((payload >> (8 * index)) & 0xFF)]
    return table[crc ^ data_id] ^ 0xFF


@jitable(inline=True)
def _frame_bits(payload: int, length: int, header_bits: int, header_crc: int, header_stuffed: int,
                header_state: int, crc15, stuff8, stuff7) -> int:
    """Bits of a classic data frame on the wire (:func:`hydrahil.bus.link._classic_bits`), from
    the header's cached CRC register and stuffing state."""
    crc, stuffed, state = header_crc, header_stuffed, header_state
    for index in range(length):
        byte = (payload >> (8 * index)) & 0xFF
        crc = ((crc << 8) & 0x7FFF) ^ crc15[((crc >> 7) ^ byte) & 0xFF]
        entry = stuff8[(state << 8) | byte]
        stuffed += entry >> 4
        state = entry & 15
    entry = stuff7[(state << 7) | (crc >> 8)]
    stuffed += entry >> 4
    entry = stuff8[((entry & 15) << 8) | (crc & 0xFF)]
    stuffed += entry >> 4
    if (entry & 15) >> 1 == 5:
        stuffed += 1
    return header_bits + 8 * length + 15 + stuffed + 13


@jitable(inline=True)
def _encode(m: int, values, counter: int, fields, field_scale, field_offset, field_low, field_high,
            msg_fields, msg_length, msg_data_id, crc8) -> tuple[int, bool]:
    """``(payload, ok)`` of message ``m`` from the sender's ``values`` (:meth:`MessageCodec.encode`);
    not ok for a value the compiled path does not encode (non-finite, raw overflow)."""
    x = counter << 8
    for f in range(msg_fields[m, 0], msg_fields[m, 1]):
        slot, shift, bits, signed, kind = fields[f, 0], fields[f, 1], fields[f, 2], fields[f, 3], fields[f, 4]
        v = values[slot]
        if not math.isfinite(v):
            return 0, False
        low, high = field_low[f], field_high[f]
        if not math.isnan(low) and v < low:
            v = low
        elif not math.isnan(high) and v > high:
            v = high
        if kind == _IDENTITY:
            r = np.rint(v)
        elif field_offset[f] == 0.0:
            r = np.rint(v / field_scale[f])
        else:
            r = np.rint((v - field_offset[f]) / field_scale[f])
        if signed:
            if not -(1 << (bits - 1)) <= r <= (1 << (bits - 1)) - 1:
                return 0, False
            x |= (int(r) & ((1 << bits) - 1)) << shift
        else:
            if not 0 <= r <= (1 << bits) - 1:
                return 0, False
            x |= int(r) << shift
    return x | _crc8_profile2(x, msg_length[m], msg_data_id[m], crc8), True


@jitable(inline=True)
def _decode(m: int, payload: int, out, fields, field_scale, field_offset, msg_fields) -> None:
    """Physical values of message ``m``'s fields into ``out`` by slot (:meth:`MessageCodec.decode`)."""
    for f in range(msg_fields[m, 0], msg_fields[m, 1]):
        slot, shift, bits, signed, kind = fields[f, 0], fields[f, 1], fields[f, 2], fields[f, 3], fields[f, 4]
        raw = (payload >> shift) & ((1 << bits) - 1)
        if signed:
            sign = 1 << (bits - 1)
            raw = (raw ^ sign) - sign
        if kind == _IDENTITY:
            out[slot] = raw
        elif field_offset[f] == 0.0 and field_scale[f] > 0.0:
            out[slot] = raw * field_scale[f]
        else:
            out[slot] = raw * field_scale[f] + field_offset[f]


# E2E receiver state per message: columns of ``rx_state`` (ints) and ``rx_heard`` (last receive time)
_LAST, _MAX_DELTA, _SYNC, _NO_NEW, _LOST, _SILENT, _AFTER_GAP = 0, 1, 2, 3, 4, 5, 6
# verdicts
_V_OK, _V_INITIAL, _V_SOME_LOST, _V_CRC, _V_REPEATED, _V_WRONG_SEQUENCE, _V_SYNC = 0, 1, 2, 3, 4, 5, 6


@jitable(inline=True)
def _check(m: int, payload: int, intact: bool, now: float, rx_state, rx_heard, msg_length, msg_data_id,
           msg_cycle, msg_e2e, crc8) -> int:
    """The profile-2 check of one frame of message ``m`` (:meth:`E2EReceiver.check`); its verdict.

    An ``intact`` frame (one the link did not corrupt) carries the CRC its sender computed
    over the same bytes and data ID, so its CRC check passes without being computed."""
    if not intact and _crc8_profile2(payload, msg_length[m], msg_data_id[m], crc8) != payload & 0xFF:
        return _V_CRC
    if msg_cycle[m] > 0.0:
        last_heard = rx_heard[m]
        rx_heard[m] = now
        if not math.isnan(last_heard):
            silent = int((now - last_heard) / msg_cycle[m] + 0.5) - 1
            if silent > 0:
                rx_state[m, _SILENT] += silent
                rx_state[m, _MAX_DELTA] = min(rx_state[m, _MAX_DELTA] + silent, 15)
                rx_state[m, _NO_NEW] = min(rx_state[m, _NO_NEW] + silent, 15)
    delta_init, sync_init, max_no_new = msg_e2e[m, 0], msg_e2e[m, 1], msg_e2e[m, 2]
    counter = (payload >> 8) & 0x0F
    window = rx_state[m, _MAX_DELTA]
    if window < 15:
        window += 1
    last = rx_state[m, _LAST]
    if last < 0 or (rx_state[m, _AFTER_GAP] and counter != last):
        rx_state[m, _AFTER_GAP] = 0
        rx_state[m, _LAST] = counter
        rx_state[m, _MAX_DELTA] = delta_init
        rx_state[m, _NO_NEW] = 0
        rx_state[m, _SYNC] = 0
        return _V_INITIAL
    delta = (counter - last) % 16
    if delta == 1 and not (rx_state[m, _NO_NEW] or rx_state[m, _SYNC]):
        rx_state[m, _MAX_DELTA] = delta_init
        rx_state[m, _LAST] = counter
        return _V_OK
    if delta == 0:
        rx_state[m, _MAX_DELTA] = window
        if rx_state[m, _NO_NEW] < 15:
            rx_state[m, _NO_NEW] += 1
        return _V_REPEATED
    if delta > window:
        rx_state[m, _NO_NEW] = 0
        rx_state[m, _SYNC] = sync_init
        if rx_state[m, _SYNC] > 0:
            rx_state[m, _MAX_DELTA] = delta_init
            rx_state[m, _LAST] = counter
        else:
            rx_state[m, _MAX_DELTA] = window
        return _V_WRONG_SEQUENCE
    rx_state[m, _MAX_DELTA] = delta_init
    rx_state[m, _LAST] = counter
    rx_state[m, _LOST] += delta - 1
    if rx_state[m, _NO_NEW] > max_no_new:
        rx_state[m, _NO_NEW] = 0
        rx_state[m, _SYNC] = sync_init
        return _V_SYNC
    rx_state[m, _NO_NEW] = 0
    if rx_state[m, _SYNC] > 0:
        rx_state[m, _SYNC] -= 1
        return _V_SYNC
    return _V_OK if delta == 1 else _V_SOME_LOST


@jitable(inline=True)
def _step_reference(t: float, kind: int, reference) -> float:
    """r(t) [m] of a step (kind 0: ``reference = [position, at]``) or a multistep (kind 1:
    ``[period, level0, level1, ...]``), as :mod:`hydrahil.controllers.references` gives it."""
    if kind == 0:
        return reference[0] if t >= reference[1] else 0.0
    levels = len(reference) - 1
    return reference[1 + int(math.floor((t if t >= 0.0 else 0.0) / reference[0])) % levels]


# -- the link: submitted frames, transmit queues, arrivals -----------------------------------
# link scalars: ``lf`` floats and ``li`` ints
_NOW, _BUS_FREE = 0, 1
_SEQ, _QUEUED, _N_SUB, _N_ARR, _DRAW, _OVERFLOW, _DROPPED, _CORRUPTED, _N_TX, _BAIL = range(10)
# columns of a pending frame (``sub`` submitted, ``queue`` per node): t, seq, message, payload, draw, sender
# (floats in ``*_f``: t, duration; ints in ``*_i``: seq, message, payload, draw, sender)
# columns of an arriving frame: ``arr_f`` t; ``arr_i`` seq, receiver, message, payload, intact (1: not corrupted)


@jitable(inline=True)
def _submit(node: int, m: int, payload: int, t: float, lf, li, sub_f, sub_i, msg_header, bitrate: float,
            crc15, stuff8, stuff7, msg_length, draws_needed: bool, n_draws: int) -> None:
    """:meth:`CanLink.submit` of a frame of message ``m`` by ``node`` from time ``t`` [s]."""
    if t < lf[_NOW]:
        if t < lf[_NOW] - 1e-9:
            li[_BAIL] = 1
            return
        t = lf[_NOW]
    if li[_N_SUB] >= CAPACITY:
        li[_BAIL] = 1
        return
    bits = _frame_bits(payload, msg_length[m], msg_header[m, 0], msg_header[m, 1], msg_header[m, 2],
                       msg_header[m, 3], crc15, stuff8, stuff7)
    draw = li[_DRAW]
    if draws_needed and draw >= n_draws:
        li[_BAIL] = 1
        return
    li[_DRAW] = draw + 1
    li[_SEQ] += 1
    k = li[_N_SUB]
    sub_f[k, 0] = t
    sub_f[k, 1] = bits / bitrate
    sub_i[k, 0] = li[_SEQ]
    sub_i[k, 1] = m
    sub_i[k, 2] = payload
    sub_i[k, 3] = draw
    sub_i[k, 4] = node
    li[_N_SUB] = k + 1


@jitable(inline=True)
def _first(n: int, times, seqs) -> int:
    """Index of the earliest of ``n`` pending entries by (time ``times[k, 0]``, sequence number
    ``seqs[k, 0]``); whole arrays, no column views (each view costs reference counting)."""
    best = 0
    for k in range(1, n):
        if times[k, 0] < times[best, 0] or (times[k, 0] == times[best, 0] and seqs[k, 0] < seqs[best, 0]):
            best = k
    return best


@jitable(inline=True)
def _run_bus(t_until: float, lf, li, sub_f, sub_i, q_f, q_i, q_len, depth: int, msg_key, msg_length,
             draws, draws_needed: bool, drop: float, corrupt: float, latency: float, jitter: float,
             last_arrival, arr_f, arr_i, tx_times, msg_receives) -> None:
    """:meth:`CanLink._run_bus`: every frame whose transmission starts by ``t_until`` [s] on the wire."""
    while True:
        start = lf[_BUS_FREE]
        n_sub = li[_N_SUB]
        if n_sub:
            k = _first(n_sub, sub_f, sub_i)
            if not li[_QUEUED] and sub_f[k, 0] > start:
                start = sub_f[k, 0]
        if start > t_until:
            return
        while li[_N_SUB]:
            k = _first(li[_N_SUB], sub_f, sub_i)
            if sub_f[k, 0] > start:
                break
            node = sub_i[k, 4]
            if depth >= 0 and q_len[node] >= depth:
                li[_OVERFLOW] += 1
            elif q_len[node] >= CAPACITY:
                li[_BAIL] = 1
                return
            else:
                j = q_len[node]
                q_f[node, j, 0] = sub_f[k, 0]
                q_f[node, j, 1] = sub_f[k, 1]
                for c in range(5):
                    q_i[node, j, c] = sub_i[k, c]
                q_len[node] = j + 1
                li[_QUEUED] += 1
            last = li[_N_SUB] - 1  # remove entry k (order within the pool does not matter)
            sub_f[k, 0] = sub_f[last, 0]
            sub_f[k, 1] = sub_f[last, 1]
            for c in range(5):
                sub_i[k, c] = sub_i[last, c]
            li[_N_SUB] = last
        if not li[_QUEUED]:
            return
        # arbitration among the nodes' head frames: (key, t, seq), lowest wins, nodes in order
        winner = -1
        for node in range(2):
            if q_len[node]:
                if winner < 0:
                    winner = node
                else:
                    a, b = msg_key[q_i[node, 0, 1]], msg_key[q_i[winner, 0, 1]]
                    if a < b or (a == b and (q_f[node, 0, 0] < q_f[winner, 0, 0] or (
                            q_f[node, 0, 0] == q_f[winner, 0, 0] and q_i[node, 0, 0] < q_i[winner, 0, 0]))):
                        winner = node
        duration = q_f[winner, 0, 1]
        m, payload, draw = q_i[winner, 0, 1], q_i[winner, 0, 2], q_i[winner, 0, 3]
        for j in range(1, q_len[winner]):  # FIFO: shift the queue up
            q_f[winner, j - 1, 0] = q_f[winner, j, 0]
            q_f[winner, j - 1, 1] = q_f[winner, j, 1]
            for c in range(5):
                q_i[winner, j - 1, c] = q_i[winner, j, c]
        q_len[winner] -= 1
        li[_QUEUED] -= 1
        # _transmit
        end = start + duration
        lf[_BUS_FREE] = end
        if duration:
            n = li[_N_TX]
            if n >= len(tx_times):
                li[_BAIL] = 1
                return
            tx_times[n, 0] = start
            tx_times[n, 1] = end
            li[_N_TX] = n + 1
        if draws_needed:
            u_drop, u_corrupt, u_jitter, u_bit = draws[draw, 0], draws[draw, 1], draws[draw, 2], draws[draw, 3]
        else:
            u_drop = u_corrupt = u_jitter = u_bit = 0.5
        if u_drop < drop:
            li[_DROPPED] += 1
            continue
        length = msg_length[m]
        intact = 1
        if length and u_corrupt < corrupt:
            intact = 0
            li[_CORRUPTED] += 1
            bit = int(u_bit * 8 * length)
            payload ^= (0x80 >> (bit & 7)) << (8 * (bit >> 3))
        arrival = end + latency + u_jitter * jitter
        receiver = 1 - winner
        t_arrive = arrival if arrival > last_arrival[receiver] else last_arrival[receiver]
        last_arrival[receiver] = t_arrive
        li[_SEQ] += 1
        if not msg_receives[m]:
            continue  # a frame the other node does not listen to: it arrives and is not for it
        n = li[_N_ARR]
        if n >= CAPACITY:
            li[_BAIL] = 1
            return
        arr_f[n, 0] = t_arrive
        arr_i[n, 0] = li[_SEQ]
        arr_i[n, 1] = receiver
        arr_i[n, 2] = m
        arr_i[n, 3] = payload
        arr_i[n, 4] = intact
        li[_N_ARR] = n + 1


# -- the two nodes and the lockstep loop -------------------------------------------------------
# plant states (PlantState), controller states (ControllerState)
_P_INIT, _P_RUNNING, _P_FAIL_SAFE = 0, 1, 2
_C_INIT, _C_RUNNING, _C_STALE = 0, 1, 2
# slots of the plant's value vector (PLANT_SIGNALS) and of the controller's (CONTROLLER_SIGNALS)
_X, _V, _PA, _PB, _SPOOL = 0, 1, 2, 3, 4
_PLANT_STATE, _F_TIMEOUT, _F_NONFINITE, _F_OVERRUN, _F_ENDSTOP, _P_REJ_CRC, _P_REJ_COUNTER, _P_REJ_LENGTH, \
    _P_OVERRUNS = 5, 6, 7, 8, 9, 10, 11, 12, 13
_COMMAND, _CONTROLLER_STATE, _STALE_SENSORS, _C_REJ_CRC, _C_REJ_COUNTER, _C_REJ_LENGTH, _C_OVERRUNS = range(7)
# entries of the ``out`` counters
OUT_OUTCOME, OUT_PLANT_STATE, OUT_FAIL_SAFE, OUT_DROPPED, OUT_CORRUPTED, OUT_OVERFLOW, OUT_TX, OUT_STEPS, \
    OUT_CONTROLLER_STATE, OUT_STALE, OUT_PLANT_TICKS, OUT_CONTROLLER_TICKS = range(12)


@jitable(inline=True)
def _emit(node: int, m: int, values, now: float, counters, lf, li, sub_f, sub_i, codec, wire) -> bool:
    """:meth:`Node.emit` of message ``m`` from ``values`` at ``now`` [s]: count, encode, protect,
    submit; False for a payload the loop does not encode."""
    fields, field_scale, field_offset, field_low, field_high, msg_fields, msg_length, msg_data_id, crc8 = codec
    msg_header, bitrate, crc15, stuff8, stuff7, draws_needed, n_draws = wire
    counter = (counters[m] + 1) % 16
    payload, ok = _encode(m, values, counter, fields, field_scale, field_offset, field_low, field_high,
                          msg_fields, msg_length, msg_data_id, crc8)
    if not ok:
        return False
    counters[m] = counter
    _submit(node, m, payload, now, lf, li, sub_f, sub_i, msg_header, bitrate, crc15, stuff8, stuff7, msg_length,
            draws_needed, n_draws)
    return True


@jitable(inline=True)
def _load_pressure(signals) -> float:
    """P_L [Pa] from the decoded chamber pressures [bar] (``robust_pi._load_pressure``)."""
    return (signals[_PA] - signals[_PB]) * 1e5


@jitable(inline=True)
def _robust_pi(r: float, signals, law, gains, anti_windup: bool, law_cycle: float, xv_max: float) -> float:
    """:meth:`RobustPI.step` on the decoded ``signals`` (slots of :data:`PLANT_SIGNALS`) for reference
    ``r`` [m]; ``law`` holds its integral and previous command, updated. The command [%]."""
    kr, kx, kv, kp, ki, ku = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5]
    x = signals[_X]
    error = r - x
    u = kr * r - kx * x + ki * law[0] - kv * signals[_V] - ku * law[1]
    if kp:
        u -= kp * _load_pressure(signals)
    clipped = u if u >= -xv_max else -xv_max
    clipped = clipped if clipped <= xv_max else xv_max
    drives_out = (u > xv_max and ki * error > 0.0) or (u < -xv_max and ki * error < 0.0)
    if not (anti_windup and drives_out):
        law[0] += law_cycle * error
    law[1] = clipped
    return 100.0 * clipped / xv_max


@jitable(inline=True)
def _printed_pi(r: float, signals, law, gains, law_cycle: float, xv_max: float) -> float:
    """:meth:`RobustPIPrinted.step` on the decoded ``signals`` for reference ``r`` [m]; ``gains`` are
    ``(K1[0], K1[1], K1[2], K2, -, -)``, ``law[0]`` its integral, updated. The command [%]."""
    x = signals[_X]
    xv = -gains[3] * law[0] - (gains[0] * x + gains[1] * signals[_V] + gains[2] * _load_pressure(signals))
    law[0] += law_cycle * (r - x)
    return smaller(larger(100.0 * xv / xv_max, -100.0), 100.0)


@jitable(inline=True)
def _control(t: float, signals, law, law_kind: int, gains, anti_windup: bool, law_cycle: float, xv_max: float,
             reference_kind: int, reference, trace, row: int) -> float:
    """:meth:`ControllerNode._control` at ``t`` [s] after the first sensor set: the law's command
    [%], its row ``(t, r, x, command)`` written into ``trace[row]``."""
    r = _step_reference(t, reference_kind, reference)
    if law_kind == LAW_PRINTED:
        command = _printed_pi(r, signals, law, gains, law_cycle, xv_max)
    else:
        command = _robust_pi(r, signals, law, gains, anti_windup, law_cycle, xv_max)
    trace[row, 0] = t
    trace[row, 1] = r
    trace[row, 2] = signals[_X]
    trace[row, 3] = command
    return command


def run_engine(duration: float, msg_fields, fields, field_scale, field_offset, field_low, field_high,
               msg_length, msg_data_id, msg_cycle, msg_e2e, msg_every, msg_header, msg_key, msg_receives,
               n_sensors: int, n_commands: int, crc8, crc15, stuff8, stuff7,
               plant_values, plant_state0, plant_period: float, timeout_ticks: int,
               controller_period: float, event_trigger: bool, stale_after_s: float, law_kind: int, gains, anti_windup: bool,
               law_cycle: float, law_xv_max: float, reference_kind: int, reference,
               bitrate: float, latency: float, jitter: float, drop: float, corrupt: float, depth: int,
               draws, draws_needed: bool, trace, tx_times, out, link_scratch, node_scratch) -> None:
    """The lockstep run of :func:`hydrahil.runtime.lockstep.run_lockstep` for a plant node and a
    controller node of the valve cylinder on a :class:`~hydrahil.bus.link.CanLink`, in one loop.

    Message order: the plant's ``n_sensors`` sensor messages, its status, the controller's
    ``n_commands`` command messages, its status. Writes the controller's law steps
    ``(t, r, x, command)`` into ``trace``, the wire time of every frame into ``tx_times``
    and the counters into ``out`` (``OUT_*``); ``out[OUT_OUTCOME]`` is ``BAILED`` where the run
    left what this loop models (then the node engine runs it). ``link_scratch`` and
    ``node_scratch`` are the working arrays of :func:`scratch`: the loop allocates nothing,
    so it compiles without numba's reference counting (an atomic operation per array per call).
    """
    n_messages = len(msg_length)
    plant_status = n_sensors
    controller_status = n_messages - 1
    # link
    lf, li, sub_f, sub_i, q_f, q_i, q_len, arr_f, arr_i, last_arrival = link_scratch
    counters, rx_state, rx_heard, pv, p_rejected, prx, cv, crx, c_rejected, law = node_scratch
    n_draws = len(draws)
    codec = (fields, field_scale, field_offset, field_low, field_high, msg_fields, msg_length, msg_data_id, crc8)
    wire = (msg_header, bitrate, crc15, stuff8, stuff7, draws_needed, n_draws)
    # plant node
    x, v, p1, p2, xv = plant_state0[0], plant_state0[1], plant_state0[2], plant_state0[3], plant_state0[4]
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
            n_arr = li[_N_ARR]
            head = _first(n_arr, arr_f, arr_i) if n_arr else -1
            arrival = arr_f[head, 0] if n_arr else math.inf
            if li[_QUEUED]:
                start = lf[_BUS_FREE]
            elif li[_N_SUB]:
                k = _first(li[_N_SUB], sub_f, sub_i)
                start = sub_f[k, 0] if sub_f[k, 0] > lf[_BUS_FREE] else lf[_BUS_FREE]
            else:
                start = math.inf
            t_event = start if start < arrival else arrival
            if t_event > t_until:
                break
            if t_event < lf[_NOW]:
                t_event = lf[_NOW]
            lf[_NOW] = t_event
            _run_bus(t_event, lf, li, sub_f, sub_i, q_f, q_i, q_len, depth, msg_key, msg_length, draws,
                     draws_needed, drop, corrupt, latency, jitter, last_arrival, arr_f, arr_i, tx_times,
                     msg_receives)
            if li[_BAIL]:
                out[OUT_OUTCOME] = BAILED
                return
            while li[_N_ARR]:
                head = _first(li[_N_ARR], arr_f, arr_i)
                now = arr_f[head, 0]
                if now > t_event:
                    break
                receiver, m, payload, intact = arr_i[head, 1], arr_i[head, 2], arr_i[head, 3], arr_i[head, 4]
                last = li[_N_ARR] - 1
                arr_f[head, 0] = arr_f[last, 0]
                for c in range(5):
                    arr_i[head, c] = arr_i[last, c]
                li[_N_ARR] = last
                verdict = _check(m, payload, intact != 0, now, rx_state, rx_heard, msg_length, msg_data_id, msg_cycle,
                                 msg_e2e, crc8)
                rejected = p_rejected if receiver == 0 else c_rejected
                if verdict == _V_CRC:
                    rejected[0] += 1
                    continue
                if verdict >= _V_REPEATED:
                    rejected[1] += 1
                    continue
                if receiver == 0:  # PlantNode.on_frame: the newest valid command, held from the next tick
                    _decode(m, payload, prx, fields, field_scale, field_offset, msg_fields)
                    pending = True
                    pending_command = prx[_COMMAND]
                    continue
                # ControllerNode.on_frame
                _decode(m, payload, crx, fields, field_scale, field_offset, msg_fields)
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
                cv[_COMMAND] = _control(now - t_ref0, crx, law, law_kind, gains, anti_windup, law_cycle, law_xv_max,
                                        reference_kind, reference, trace, n_trace)
                n_trace += 1
                for mc in range(n_sensors + 1, n_sensors + 1 + n_commands):
                    if not _emit(1, mc, cv, now, counters, lf, li, sub_f, sub_i, codec, wire):
                        out[OUT_OUTCOME] = BAILED
                        return
            if li[_BAIL]:
                out[OUT_OUTCOME] = BAILED
                return
        if t_tick > end:
            break
        now = t_tick
        if p_next == t_tick:  # -- PlantNode.on_tick
            if now >= p_last_tick:
                for value in (x, v, p1, p2, xv):
                    if not math.isfinite(value):
                        out[OUT_OUTCOME] = BAILED
                        return
                x, v, p1, p2, xv, _, end_stop = advance_held(x, v, p1, p2, xv, xv_cmd, plant_values,
                                                             now - p_last_tick)
                for value in (x, v, p1, p2, xv):
                    if not math.isfinite(value):
                        out[OUT_OUTCOME] = BAILED
                        return
                p_last_tick = now
            pv[_X] = x
            pv[_V] = v
            pv[_PA] = p1 * 1e-5
            pv[_PB] = p2 * 1e-5
            spool = xv
            if tau_v == 0.0:
                spool = xv_cmd if xv_cmd >= -xv_max else -xv_max
                spool = spool if spool <= xv_max else xv_max
            pv[_SPOOL] = 100.0 * spool / xv_max
            for m in range(n_sensors):
                if p_ticks % msg_every[m] == 0:
                    if not _emit(0, m, pv, now, counters, lf, li, sub_f, sub_i, codec, wire):
                        out[OUT_OUTCOME] = BAILED
                        return
            # PlantNode._take_command
            if pending:
                command = pending_command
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
                    p_state = _P_FAIL_SAFE
                    timeout_flag = 1
                    fail_safe_entries += 1
                    for mr in range(n_sensors + 1, n_sensors + 1 + n_commands):  # inbox.reset_counters()
                        rx_state[mr, _AFTER_GAP] = 1
            if p_ticks % msg_every[plant_status] == 0:
                pv[_PLANT_STATE] = p_state
                pv[_F_TIMEOUT] = 1 if (timeout_flag or fail_safe_entries > fail_safe_reported) else 0
                fail_safe_reported = fail_safe_entries
                pv[_F_NONFINITE] = 0
                pv[_F_OVERRUN] = 0
                pv[_F_ENDSTOP] = 1 if end_stop else 0
                pv[_P_REJ_CRC] = min(p_rejected[0], 4095)
                pv[_P_REJ_COUNTER] = min(p_rejected[1], 4095)
                pv[_P_REJ_LENGTH] = min(p_rejected[2], 255)
                pv[_P_OVERRUNS] = 0
                if not _emit(0, plant_status, pv, now, counters, lf, li, sub_f, sub_i, codec, wire):
                    out[OUT_OUTCOME] = BAILED
                    return
            p_ticks += 1
            p_next = plant_period + p_ticks * plant_period
        if c_next == t_tick:  # -- ControllerNode.on_tick
            if c_state == _C_RUNNING and now - last_valid_set > stale_after_s:
                c_state = _C_STALE
                stale_entries += 1
                for mr in range(n_sensors):
                    rx_state[mr, _AFTER_GAP] = 1
            send_zero = c_state != _C_RUNNING
            if c_state == _C_RUNNING and not event_trigger:
                if n_trace >= len(trace):
                    out[OUT_OUTCOME] = BAILED
                    return
                cv[_COMMAND] = _control(now - t_ref0, crx, law, law_kind, gains, anti_windup, law_cycle, law_xv_max,
                                        reference_kind, reference, trace, n_trace)
                n_trace += 1
            elif send_zero:
                cv[_COMMAND] = 0.0
            if send_zero or not event_trigger and c_state == _C_RUNNING:
                for mc in range(n_sensors + 1, n_sensors + 1 + n_commands):
                    if not _emit(1, mc, cv, now, counters, lf, li, sub_f, sub_i, codec, wire):
                        out[OUT_OUTCOME] = BAILED
                        return
            if c_ticks % msg_every[controller_status] == 0:
                cv[_CONTROLLER_STATE] = c_state
                cv[_STALE_SENSORS] = 1 if c_state == _C_STALE else 0
                cv[_C_REJ_CRC] = min(c_rejected[0], 4095)
                cv[_C_REJ_COUNTER] = min(c_rejected[1], 4095)
                cv[_C_REJ_LENGTH] = min(c_rejected[2], 255)
                cv[_C_OVERRUNS] = 0
                if not _emit(1, controller_status, cv, now, counters, lf, li, sub_f, sub_i, codec, wire):
                    out[OUT_OUTCOME] = BAILED
                    return
            c_ticks += 1
            c_next = controller_period + c_ticks * controller_period
        if li[_BAIL]:
            out[OUT_OUTCOME] = BAILED
            return
    out[OUT_OUTCOME] = DONE
    out[OUT_PLANT_STATE] = p_state
    out[OUT_FAIL_SAFE] = fail_safe_entries
    out[OUT_DROPPED] = li[_DROPPED]
    out[OUT_CORRUPTED] = li[_CORRUPTED]
    out[OUT_OVERFLOW] = li[_OVERFLOW]
    out[OUT_TX] = li[_N_TX]
    out[OUT_STEPS] = n_trace
    out[OUT_CONTROLLER_STATE] = c_state
    out[OUT_STALE] = stale_entries
    out[OUT_PLANT_TICKS] = p_ticks
    out[OUT_CONTROLLER_TICKS] = c_ticks


def scratch(n_messages: int) -> tuple[tuple, tuple]:
    """Fresh working arrays of :func:`run_engine` for ``n_messages`` messages: the link's
    (clock, counters, submitted, queued and arriving frames, last arrivals) and the nodes'
    (alive counters, receive checks, value vectors, rejection counters, law state)."""
    link = (np.full(2, -math.inf), np.zeros(10, dtype=np.int64), np.empty((CAPACITY, 2)),
            np.empty((CAPACITY, 5), dtype=np.int64), np.empty((2, CAPACITY, 2)),
            np.empty((2, CAPACITY, 5), dtype=np.int64), np.zeros(2, dtype=np.int64), np.empty((CAPACITY, 1)),
            np.empty((CAPACITY, 5), dtype=np.int64), np.full(2, -math.inf))
    rx_state = np.zeros((n_messages, 7), dtype=np.int64)
    rx_state[:, _LAST] = -1
    nodes = (np.zeros(n_messages, dtype=np.int64), rx_state, np.full(n_messages, math.nan),
             np.zeros(len(PLANT_SIGNALS)), np.zeros(3, dtype=np.int64), np.zeros(len(CONTROLLER_SIGNALS)),
             np.zeros(len(CONTROLLER_SIGNALS)), np.zeros(len(PLANT_SIGNALS)), np.zeros(3, dtype=np.int64),
             np.zeros(2))
    return link, nodes


# -- building, compiling and running -----------------------------------------------------------


@dataclass(frozen=True)
class CompiledPlant:
    """The plant node after a compiled run: what sweeps and studies read of it."""

    state: object  # PlantState
    fail_safe_entries: int
    ticks: int
    codec: object
    drive: object


@dataclass(frozen=True)
class CompiledController:
    """The controller node after a compiled run: its law-step trace and counters."""

    trace: object  # LabelledTrace, the controller's layout
    drive: object
    state: object  # ControllerState
    steps: int
    stale_entries: int
    ticks: int


@dataclass(frozen=True)
class CompiledLink:
    """The link after a compiled run: its counters and the wire time of every frame."""

    bitrate: float
    dropped: int
    corrupted: int
    tx_overflow: int
    intervals: np.ndarray  # (n, 2) start and end of every frame put on the wire [s]

    def busy_intervals(self) -> np.ndarray:
        """(start, end) of every frame put on the wire, shape (n, 2) [s]."""
        return self.intervals

    @property
    def busy_time_s(self) -> float:
        """Total time the bus was occupied, interframe spaces included [s] (as :attr:`CanLink.busy_time_s`)."""
        if not len(self.intervals):
            return 0.0
        return float(np.sum(self.intervals[:, 1] - self.intervals[:, 0]))


@dataclass(frozen=True)
class CompiledRun:
    """One lockstep run done by the compiled loop: the fields of
    :class:`~hydrahil.study.LockstepRun` that tables and judgements read."""

    spec: object
    plant: CompiledPlant
    controller: CompiledController
    link: CompiledLink
    wall_s: float
    faults: None = None


@dataclass
class CompiledPlan:
    """Everything of a configuration that does not change from run to run (tables of the
    matrix, the law, the reference, the nodes' timing), built once per process."""

    arrays: dict
    plant_node: Any
    controller_node: Any


def _engine_impl():
    """The compiled :func:`run_engine`, or None (numba missing, ``HYDRAHIL_JIT=0``, or it failed)."""
    global _engine
    with _engine_lock:
        if not jit_enabled():
            return None
        if _engine is None:
            from hydrahil import jit
            # numba's inliner notes scopes it renamed while inlining the helpers (the results are
            # the node engine's to the bit, tests/test_compiled_lockstep.py); not the user's concern
            try:
                from numba.core.errors import NumbaIRAssumptionWarning
                warnings.filterwarnings("ignore", message=r"variable '.*' is not in scope",
                                        category=NumbaIRAssumptionWarning)
                _engine = jit._compile(run_engine, None, _nrt=False)
            except Exception as exc:  # ImportError, numba's typing and lowering errors
                _give_up(exc)
        return _engine or None


def _give_up(exc: Exception) -> None:
    """The compiled loop failed to compile: one warning, and every later run on the nodes."""
    global _engine
    from hydrahil import jit
    _engine = False
    jit._warn(f"{type(exc).__name__} in the compiled lockstep loop")


def _field_rows(codec, slots: tuple[str, ...]) -> list[tuple] | str:
    """Rows ``(slot, shift, bits, signed, kind, scale, offset, low, high)`` of a message's fields
    (E2E fields left out), or why the compiled loop cannot encode it."""
    from cantools.database.conversion import IdentityConversion, LinearConversion, NamedSignalConversion

    from hydrahil.bus.codec import MessageCodec

    if type(codec) is not MessageCodec or codec.fallback_reason is not None or codec.is_fd or codec.length > 8:
        return f"message {codec.name} is not a classic E2E-protected message on the precompiled path"
    rows = []
    for signal in codec.message.signals:
        if signal.name in (codec.crc_name, codec.counter_name):
            continue
        conversion: Any = signal.conversion
        if type(conversion) is NamedSignalConversion:
            conversion = getattr(conversion, "_conversion", None)
        if type(conversion) is IdentityConversion and not conversion.is_float:
            kind = _IDENTITY
        elif type(conversion) is LinearConversion and not conversion.is_float:
            kind = _LINEAR
        else:
            return f"signal {signal.name}: conversion {type(conversion).__name__}"
        if signal.byte_order != "little_endian" or signal.length > 32 or signal.name not in slots:
            return f"signal {signal.name} is not a little-endian field of the valve cylinder's matrix"
        low = math.nan if signal.minimum is None else float(signal.minimum)
        high = math.nan if signal.maximum is None else float(signal.maximum)
        rows.append((slots.index(signal.name), signal.start, signal.length, int(signal.is_signed), kind,
                     float(conversion.scale), float(conversion.offset), low, high))
    return rows


def _plan_key(spec) -> str:
    """The spec without what changes from run to run (plant parameters and start, the link, the
    law's gains: a gain search's candidates share one plan)."""
    gains = spec.law_gains()
    settings = {name: None if name in gains else value for name, value in spec.law_settings.items()}
    return repr(replace(spec, params={}, x0=0.0, link=type(spec.link)(), law_settings=settings))


def compiled_plan(spec) -> CompiledPlan | str:
    """The compiled loop's tables for ``spec`` (cached per configuration), or why it does not qualify."""
    if spec.link.bitrate is None:  # the link is not part of the cache key
        return "an ideal link (no bit rate)"
    if spec.reference is not None and not isinstance(spec.reference, str):  # its repr is no key
        return "a made reference (not a step or multistep text)"
    key = _plan_key(spec)
    plan = _plans.get(key)
    if plan is None:
        plan = _plans[key] = _build_plan(spec)
    if isinstance(plan, str):
        return plan
    if _engine_impl() is None:  # asked each time: HYDRAHIL_JIT may change
        return "numba missing or HYDRAHIL_JIT=0"
    return plan


#: Simulated time of the run :func:`prepare` makes to have the loop compiled [s].
PREPARE_S = 0.01


def prepare(specs) -> int:
    """Build the plans of ``specs`` and load the compiled loop and the plant kernels in this
    process before any run, so worker processes forked afterwards start with them; how many
    of ``specs`` the compiled loop takes (one that outgrows its queues still goes back)."""
    from hydrahil import jit

    plans = [compiled_plan(spec) for spec in specs]
    jit.resolve_kernels()
    first = next((spec for spec, plan in zip(specs, plans) if not isinstance(plan, str)), None)
    if first is None:
        return 0
    # numba compiles (or loads) the loop at its first call, for the types of its arguments
    run_compiled(replace(first, duration_s=PREPARE_S))
    return sum(not isinstance(plan, str) for plan in plans)


def _build_plan(spec) -> CompiledPlan | str:
    from hydrahil.bus import link as link_model
    from hydrahil.bus.crc import CRC8_AUTOSAR_TABLE
    from hydrahil.controllers.references import MultiStepReference, StepReference
    from hydrahil.controllers.robust_pi import RobustPI, RobustPIPrinted
    from hydrahil.nodes.controller_node import ControllerNode
    from hydrahil.nodes.plant_node import PlantNode
    from hydrahil.plants.valve_cylinder import ValveCylinderPlant

    if spec.faults:
        return "faults are injected (node engine)"
    if spec.binding is not None or spec.device != "native":
        return "not the drive's own matrix with one plant node"
    if not spec.record or spec.duration_s is None:
        return "a run without a trace or a duration"
    plant, controller = spec.nodes()
    if type(plant) is not PlantNode or type(controller) is not ControllerNode:
        return "nodes other than the native plant and controller"
    law = controller.law
    if type(plant.plant) is not ValveCylinderPlant or type(law) not in (RobustPI, RobustPIPrinted):
        return "a drive or law other than the valve cylinder's robust-pi or robust-pi-printed"
    if plant.stages or controller.stages or plant.phase_s is not None:
        return "nodes with stages or a phase"
    if controller.pairing_window_s is not None:
        return "a pairing window"
    reference = controller.reference
    if type(reference) is StepReference:
        reference_kind, reference_values = 0, [reference.position, reference.at]
    elif type(reference) is MultiStepReference:
        reference_kind, reference_values = 1, [reference.period_s, *map(float, reference.levels)]
    else:
        return f"reference {reference} is not a step or multistep"
    if plant.status_codec is None or controller.status_codec is None:
        return "a matrix without status messages"
    messages: list[tuple[Any, tuple[str, ...], int]] = [(c, PLANT_SIGNALS, plant.every[c.name]) for c in plant.sensor_codecs]
    messages.append((plant.status_codec, PLANT_SIGNALS, plant.every[plant.status_codec.name]))
    messages += [(c, CONTROLLER_SIGNALS, 1) for c in controller.command_codecs]
    messages.append((controller.status_codec, CONTROLLER_SIGNALS, controller.every[controller.status_codec.name]))
    if [c.name for c in controller.rx] != [c.name for c in plant.sensor_codecs] or \
            [c.name for c in plant.rx] != [c.name for c in controller.command_codecs]:
        return "nodes that listen to other messages"
    field_rows: list[tuple] = []
    bounds, headers, keys, receives = [], [], [], []
    for index, (codec, slots, _) in enumerate(messages):
        rows = _field_rows(codec, slots)
        if isinstance(rows, str):
            return rows
        bounds.append((len(field_rows), len(field_rows) + len(rows)))
        field_rows += rows
        headers.append(link_model._classic_header(codec.frame_id, codec.is_extended_id, False, codec.length))
        keys.append(link_model._arbitration_key(codec.frame_id, codec.is_extended_id, False))
        receives.append(codec.name in [c.name for c in controller.rx + plant.rx])
    table = np.array(field_rows, dtype=float).reshape(-1, 9)
    law_kind = LAW_PRINTED if type(law) is RobustPIPrinted else LAW_ROBUST_PI
    gains, anti_windup = _gains_row(law), law_kind == LAW_ROBUST_PI and bool(law.anti_windup)
    arrays = {
        "msg_fields": np.array(bounds, dtype=np.int64),
        "fields": table[:, :5].astype(np.int64),
        "field_scale": table[:, 5].copy(), "field_offset": table[:, 6].copy(),
        "field_low": table[:, 7].copy(), "field_high": table[:, 8].copy(),
        "msg_length": np.array([c.length for c, _, _ in messages], dtype=np.int64),
        "msg_data_id": np.array([c.data_id for c, _, _ in messages], dtype=np.int64),
        "msg_cycle": np.array([c.cycle_s for c, _, _ in messages], dtype=float),
        "msg_e2e": np.array([[c.check_config["max_delta_counter_init"], c.check_config["sync_counter_init"],
                              c.check_config["max_no_new_or_repeated_data"]] for c, _, _ in messages], dtype=np.int64),
        "msg_every": np.array([every for _, _, every in messages], dtype=np.int64),
        "msg_header": np.array(headers, dtype=np.int64),
        "msg_key": np.array(keys, dtype=np.int64),
        "msg_receives": np.array(receives, dtype=np.bool_),
        "n_sensors": len(plant.sensor_codecs), "n_commands": len(controller.command_codecs),
        "crc8": np.array(CRC8_AUTOSAR_TABLE, dtype=np.int64), "crc15": np.array(link_model._CRC15, dtype=np.int64),
        "stuff8": np.array(link_model._STUFF8, dtype=np.int64), "stuff7": np.array(link_model._STUFF7, dtype=np.int64),
        "plant_period": plant.period_s * 1.0, "timeout_ticks": plant.timeout_ticks,
        "controller_period": controller.period_s * 1.0, "event_trigger": controller.trigger == "event",
        "stale_after_s": controller.stale_after_s,
        "law_kind": law_kind, "gains": gains, "anti_windup": anti_windup, "law_cycle": law.cycle_s,
        "law_xv_max": law.params.xv_max,  # the law's own rated opening (nominal), not the plant's
        "reference_kind": reference_kind, "reference": np.array(reference_values, dtype=float),
    }
    return CompiledPlan(arrays, plant, controller)


def _gains_row(law) -> np.ndarray:
    """The loop's gain row of ``law`` (robust-pi or robust-pi-printed) as it is now."""
    from hydrahil.controllers.robust_pi import RobustPIPrinted

    if type(law) is RobustPIPrinted:
        return printed_gains_row(law.K1, law.K2)
    return np.array([law.kr, law.kx, law.kv, law.kp, law.ki, law.ku], dtype=float)


def printed_gains_row(k1, k2: float) -> np.ndarray:
    """The loop's gain row of :class:`~hydrahil.controllers.robust_pi.RobustPIPrinted` with state
    gains ``k1`` [m/m, m s/m, m/Pa] and integral gain ``k2`` [1/s]."""
    return np.array([*np.asarray(k1, dtype=float), float(k2), 0.0, 0.0])


def run_compiled(spec, law_gains=None) -> CompiledRun | None:
    """``spec``'s lockstep run through the compiled loop, or None when the node engine must run it
    (see :func:`compiled_plan`; also a run that leaves what the loop models, e.g. a diverging plant).

    ``law_gains``: the law's gain row for this run instead of the spec's (a gain search's
    candidate; :func:`printed_gains_row` for robust-pi-printed); by default the plan's law with
    the spec's :meth:`~hydrahil.run_spec.RunSpec.law_gains` set on it."""
    plan = compiled_plan(spec)
    if isinstance(plan, str):
        return None
    if law_gains is None and spec.law_gains():  # the plan is shared by every candidate's gains
        law = copy.copy(plan.controller_node.law)
        spec.set_law_gains(law)
        law_gains = _gains_row(law)
    from hydrahil.nodes.controller_node import ControllerState
    from hydrahil.nodes.plant_node import PlantState
    from hydrahil.trace import controller_trace

    engine = _engine_impl()
    if engine is None:
        return None
    wall = time.perf_counter()
    plant = spec.drive.make_plant(params=dict(spec.params), x0=spec.x0)
    link = spec.link
    a = plan.arrays
    duration = spec.duration_s
    plant_ticks = int(duration / a["plant_period"]) + 2
    controller_ticks = int(duration / a["controller_period"]) + 2
    frames = (a["n_sensors"] + 1) * plant_ticks + (2 * a["n_commands"] + 1) * (controller_ticks + plant_ticks) + 16
    draws_needed = bool(link.drop or link.corrupt or link.jitter_s)
    draws = np.random.default_rng(link.seed).random((frames, 4)) if draws_needed else np.empty((0, 4))
    trace = np.empty((plant_ticks + controller_ticks, 4))
    tx_times = np.empty((frames, 2))
    out = np.zeros(12, dtype=np.int64)
    depth = -1 if link.tx_queue_depth is None else int(link.tx_queue_depth)
    try:
        engine(float(duration), a["msg_fields"], a["fields"], a["field_scale"], a["field_offset"], a["field_low"],
               a["field_high"], a["msg_length"], a["msg_data_id"], a["msg_cycle"], a["msg_e2e"], a["msg_every"],
               a["msg_header"], a["msg_key"], a["msg_receives"], a["n_sensors"], a["n_commands"], a["crc8"],
               a["crc15"], a["stuff8"], a["stuff7"], tuple(plant.params.kernel_values), np.array(plant.state, dtype=float),
               a["plant_period"], a["timeout_ticks"], a["controller_period"], a["event_trigger"], a["stale_after_s"],
               a["law_kind"], a["gains"] if law_gains is None else np.asarray(law_gains, dtype=float),
               a["anti_windup"], a["law_cycle"], a["law_xv_max"], a["reference_kind"], a["reference"],
               float(link.bitrate), float(link.latency_s), float(link.jitter_s), float(link.drop),
               float(link.corrupt), depth, draws, draws_needed, trace, tx_times, out, *scratch(len(a["msg_length"])))
    except (ArithmeticError, ValueError):  # the plant's integration failed: the node engine says how
        return None
    except Exception as exc:  # numba compiles at the first call: a typing or lowering error shows here
        _give_up(exc)
        return None
    if out[OUT_OUTCOME] != DONE:
        return None
    node = plan.controller_node
    layout = controller_trace({n: node.trace.unit(n) for n in node.trace.tracked()},
                              {n: node.trace.unit(n) for n in node.trace.names("command")})
    layout.extend(trace[:out[OUT_STEPS]])
    wall = time.perf_counter() - wall
    return CompiledRun(
        spec,
        CompiledPlant(PlantState(int(out[OUT_PLANT_STATE])), int(out[OUT_FAIL_SAFE]), int(out[OUT_PLANT_TICKS]),
                      plan.plant_node.codec, spec.drive),
        CompiledController(layout, spec.drive, ControllerState(int(out[OUT_CONTROLLER_STATE])), int(out[OUT_STEPS]),
                           int(out[OUT_STALE]), int(out[OUT_CONTROLLER_TICKS])),
        CompiledLink(float(link.bitrate), int(out[OUT_DROPPED]), int(out[OUT_CORRUPTED]), int(out[OUT_OVERFLOW]),
                     tx_times[:out[OUT_TX]]),  # a view: the buffer is this run's own
        wall)
