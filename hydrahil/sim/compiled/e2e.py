"""The E2E check of a frame in the compiled loop (:meth:`hydrahil.matrix.e2e.E2EReceiver.check`).

The counter state machine is :func:`hydrahil.matrix.e2e.counter_check` itself, the CRC and
counter of a payload held as an ``int`` :mod:`hydrahil.matrix.e2e_profiles`' functions: the
node engine's arithmetic, compiled.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hydrahil.jit import jitable
from hydrahil.matrix.e2e import V_CRC, counter_check, silent_cycles
from hydrahil.matrix.e2e_profiles import e2e_counter, e2e_intact

# E2E receiver state per message: columns of ``rx_state`` (ints); ``rx_heard`` is the last receive time [s]
LAST, MAX_DELTA, SYNC, NO_NEW, LOST, SILENT, AFTER_GAP = 0, 1, 2, 3, 4, 5, 6


class E2ETables(NamedTuple):
    """What the receivers check per message ``m`` (rows in the loop's message order)."""

    msg_cycle: np.ndarray  # (n,) its cycle [s], 0 for an event message
    msg_e2e: np.ndarray    # (n, 3) max_delta_counter_init, sync_counter_init, max_no_new_or_repeated_data


@jitable(inline=True)
def check(m: int, payload: int, intact: bool, now: float, rx_state: np.ndarray, rx_heard: np.ndarray,
          msg_length: np.ndarray, msg_data_id: np.ndarray, msg_profile: np.ndarray, msg_data_id_mode: np.ndarray,
          crc_tables: np.ndarray, e2e: E2ETables) -> int:
    """The E2E check of one frame of message ``m`` received at ``now`` [s]
    (:meth:`E2EReceiver.check`, the same :func:`~hydrahil.matrix.e2e.counter_check`); its
    verdict (``V_*`` of :mod:`hydrahil.matrix.e2e`).

    An ``intact`` frame (one the link did not corrupt) carries the CRC its sender computed
    over the same bytes and data ID, so its CRC check passes without being computed."""
    profile = msg_profile[m]
    if not intact and not e2e_intact(profile, payload, msg_length[m], msg_data_id[m], msg_data_id_mode[m],
                                     crc_tables):
        return V_CRC
    cycle = e2e.msg_cycle[m]
    if cycle > 0.0:
        last_heard = rx_heard[m]
        rx_heard[m] = now
        if not math.isnan(last_heard):
            silent = silent_cycles(now, last_heard, cycle)
            if silent > 0:
                rx_state[m, SILENT] += silent
                rx_state[m, MAX_DELTA] = min(rx_state[m, MAX_DELTA] + silent, 15)
                rx_state[m, NO_NEW] = min(rx_state[m, NO_NEW] + silent, 15)
    config = e2e.msg_e2e
    verdict, last, max_delta, no_new, sync, after_gap, lost = counter_check(
        profile, e2e_counter(profile, payload), rx_state[m, LAST], rx_state[m, MAX_DELTA], rx_state[m, NO_NEW],
        rx_state[m, SYNC], rx_state[m, AFTER_GAP] != 0, config[m, 0], config[m, 1], config[m, 2])
    rx_state[m, LAST] = last
    rx_state[m, MAX_DELTA] = max_delta
    rx_state[m, NO_NEW] = no_new
    rx_state[m, SYNC] = sync
    rx_state[m, AFTER_GAP] = 1 if after_gap else 0
    rx_state[m, LOST] += lost
    return verdict
