"""AUTOSAR E2E profile 2 as laid down by the CAN-matrix contract.

CRC-8 (AUTOSAR polynomial, :mod:`hydrahil.matrix.crc`) in byte 0, a 4-bit alive counter in
the low nibble of byte 1, one data ID per message (profile 2's DataIDList holding the
same ID for every counter value).

The receive side is the profile-2 check state machine (AUTOSAR E2E library,
``E2E_P02Check``; legacy mapping of its status: INITIAL passes, SYNC does not). It is
run once per received frame, each a call with new data; the cycles of the message
that passed without a frame since the last one (from the receive times and the DBC
cycle time) are the calls without (:meth:`E2EReceiver.no_new_data`): each widens the
counter window by one, as AUTOSAR's cyclic calls do. A frame of the wrong length or CRC
leaves the state untouched (it is no frame of the sender and must not widen the window
for the next one).
"""
from __future__ import annotations

from enum import Enum

from hydrahil.jit import jitable
from hydrahil.matrix.crc import profile2_crc, profile2_crc_of_length

COUNTER_MODULO = 16
#: Where AUTOSAR saturates MaxDeltaCounter and NoNewOrRepeatedDataCounter.
COUNT_SATURATION = 15
#: Defaults of the profile-2 check configuration when the DBC sets none.
MAX_DELTA_COUNTER_INIT = 1
SYNC_COUNTER_INIT = 0
MAX_NO_NEW_OR_REPEATED_DATA = COUNT_SATURATION  # never exceeded: the node's receive timeout resynchronises
#: Where the frame counts a status frame reports saturate [frames], the largest values of
#: their DBC signals: ``RejectedCrc`` and ``RejectedCounter`` are 12 bits wide,
#: ``RejectedLength`` and ``Overruns`` 8 bits (every DBC in ``dbc/``, tests/matrix/test_dbc_contract.py).
REJECTED_COUNT_LIMIT = (1 << 12) - 1
SHORT_COUNT_LIMIT = (1 << 8) - 1


class Verdict(str, Enum):  # noqa: UP042 - str() and f-strings of a member stay "Verdict.OK"
    """Outcome of the E2E check of one received frame (value: its key in the counts)."""

    OK = "ok"                          # counter advanced by one
    OK_SOME_LOST = "ok_some_lost"      # counter advanced by 2..MaxDeltaCounter: frames lost
    INITIAL = "initial"                # first frame, or first new counter after a timeout
    LENGTH = "length"                  # wrong DLC: never decoded
    CRC = "crc"                        # CRC mismatch: corrupted or wrong data ID (WRONGCRC)
    REPEATED = "counter"               # alive counter repeated: stale or duplicated frame
    WRONG_SEQUENCE = "wrong_sequence"  # counter jumped beyond MaxDeltaCounter
    SYNC = "sync"                      # new counter, but still resynchronising
    NO_NEW_DATA = "no_new_data"        # a receive cycle without a frame


#: Verdicts whose frame is used.
PASSING = frozenset({Verdict.OK, Verdict.OK_SOME_LOST, Verdict.INITIAL})
#: Verdicts of a received frame that is rejected (counted, never decoded).
REJECTING = (Verdict.CRC, Verdict.REPEATED, Verdict.LENGTH, Verdict.WRONG_SEQUENCE, Verdict.SYNC)

# Enum member lookups are slow on the per-frame path
_OK, _SOME_LOST, _INITIAL = Verdict.OK, Verdict.OK_SOME_LOST, Verdict.INITIAL
_LENGTH, _CRC, _REPEATED = Verdict.LENGTH, Verdict.CRC, Verdict.REPEATED
_WRONG_SEQUENCE, _SYNC, _NO_NEW_DATA = Verdict.WRONG_SEQUENCE, Verdict.SYNC, Verdict.NO_NEW_DATA


# Verdict codes of :func:`counter_check` (the compiled loop's too), and their verdicts.
V_OK, V_INITIAL, V_SOME_LOST, V_CRC, V_REPEATED, V_WRONG_SEQUENCE, V_SYNC = range(7)
_VERDICTS = (_OK, _INITIAL, _SOME_LOST, _CRC, _REPEATED, _WRONG_SEQUENCE, _SYNC)


@jitable(inline=True)
def silent_cycles(now: float, last_heard: float, cycle_s: float) -> int:
    """Message cycles that passed without a frame between a frame heard at ``last_heard`` and
    one at ``now`` [s], for the cycle time ``cycle_s`` [s]."""
    return int((now - last_heard) / cycle_s + 0.5) - 1


@jitable(inline=True)
def counter_check(counter: int, last: int, max_delta: int, no_new: int, sync: int, after_gap: bool,
                  delta_init: int, sync_init: int, max_no_new: int) -> tuple[int, int, int, int, int, bool, int]:
    """The profile-2 counter check of one frame whose length and CRC passed.

    ``counter`` is the frame's alive counter, ``last`` the last accepted one (-1: none yet),
    ``max_delta``, ``no_new`` and ``sync`` AUTOSAR's MaxDeltaCounter,
    NoNewOrRepeatedDataCounter and SyncCounter, ``after_gap`` whether the receiver was
    reset; the last three arguments its configuration (:class:`E2EReceiver`). Returns
    ``(verdict, last, max_delta, no_new, sync, after_gap, lost)``: a ``V_*`` code, the new
    state and the counter values the frame skipped. Used by :meth:`E2EReceiver.check` and
    by the compiled loop (:mod:`hydrahil.sim.compiled`).
    """
    window = max_delta
    if window < COUNT_SATURATION:
        window += 1
    if last < 0 or (after_gap and counter != last):
        return V_INITIAL, counter, delta_init, 0, 0, False, 0
    delta = (counter - last) % COUNTER_MODULO
    if delta == 1 and not (no_new or sync):  # the usual frame
        return V_OK, counter, delta_init, no_new, sync, after_gap, 0
    if delta == 0:
        if no_new < COUNT_SATURATION:
            no_new += 1
        return V_REPEATED, last, window, no_new, sync, after_gap, 0
    if delta > window:
        if sync_init > 0:
            return V_WRONG_SEQUENCE, counter, delta_init, 0, sync_init, after_gap, 0
        return V_WRONG_SEQUENCE, last, window, 0, sync_init, after_gap, 0
    if no_new > max_no_new:
        return V_SYNC, counter, delta_init, 0, sync_init, after_gap, delta - 1
    if sync > 0:
        return V_SYNC, counter, delta_init, 0, sync - 1, after_gap, delta - 1
    return (V_OK if delta == 1 else V_SOME_LOST), counter, delta_init, 0, sync, after_gap, delta - 1


def protect(payload: bytearray, counter: int, data_id: int) -> None:
    """Write ``counter`` into byte 1 (low nibble) and the CRC into byte 0, in place."""
    payload[1] = (payload[1] & 0xF0) | (counter & 0x0F)
    crc = profile2_crc(payload, data_id)
    assert crc is not None, "an E2E-protected payload holds at least CRC and counter bytes"
    payload[0] = crc


class E2EReceiver:
    """Receive-side state of one message: length, CRC and the profile-2 counter check.

    Parameters
    ----------
    data_id : int
        E2E data ID (0..255).
    length : int
        Payload length the DBC gives [bytes].
    cycle_s : float
        Cycle time of the message [s]; 0: no silent cycles are counted.
    max_delta_counter_init : int
        AUTOSAR ``MaxDeltaCounterInit``: the next frame may skip up to this many
        counter values (the window grows by one per further check without a pass).
    sync_counter_init : int
        AUTOSAR ``SyncCounterInit``: frames in sequence needed after a counter jump
        beyond the window before frames pass again (0: the jump is simply rejected).
    max_no_new_or_repeated_data : int
        AUTOSAR ``MaxNoNewOrRepeatedData``: repeated (or missing) frames tolerated in a
        row before the next new one is taken for a resynchronisation.

    ``lost`` counts the counter values skipped by passing frames, ``silent_cycles`` the
    message cycles that passed without a frame.
    """

    __slots__ = (
        "_crc",
        "_last",
        "after_gap",
        "cycle_s",
        "data_id",
        "last_heard",
        "length",
        "lost",
        "max_delta_counter",
        "max_delta_counter_init",
        "max_no_new_or_repeated_data",
        "no_new_or_repeated",
        "silent_cycles",
        "sync_counter",
        "sync_counter_init",
    )

    def __init__(self, data_id: int, length: int, cycle_s: float = 0.0,
                 max_delta_counter_init: int = MAX_DELTA_COUNTER_INIT,
                 sync_counter_init: int = SYNC_COUNTER_INIT,
                 max_no_new_or_repeated_data: int = MAX_NO_NEW_OR_REPEATED_DATA):
        self.data_id = data_id
        self.length = length
        self.cycle_s = cycle_s
        self.max_delta_counter_init = max_delta_counter_init
        self.sync_counter_init = sync_counter_init
        self.max_no_new_or_repeated_data = max_no_new_or_repeated_data
        self._last = -1  # -1: waiting for the first frame
        self.max_delta_counter = 0
        self.sync_counter = 0
        self.no_new_or_repeated = 0
        self.lost = 0
        self.silent_cycles = 0
        self.after_gap = False
        self.last_heard: float | None = None
        # checked payloads have ``length`` bytes: the unrolled CRC (the generic one for a data ID
        # that is no byte, so that it raises as it always did)
        self._crc = profile2_crc_of_length(length) if 0 <= data_id <= 255 else profile2_crc

    @property
    def last_counter(self) -> int | None:
        """The last accepted alive counter; None while waiting for the first frame."""
        return self._last if self._last >= 0 else None

    def check(self, data: bytes | bytearray, now: float | None = None) -> Verdict:
        """Judge one payload received at ``now`` [s] and update the counter state.

        Without ``now`` (or without a cycle time) no silent cycles are counted.
        """
        if len(data) != self.length:
            return _LENGTH
        if self._crc(data, self.data_id) != data[0]:
            return _CRC
        if now is not None and self.cycle_s > 0.0:
            last_heard, self.last_heard = self.last_heard, now
            if last_heard is not None:
                silent = silent_cycles(now, last_heard, self.cycle_s)
                if silent > 0:
                    self.no_new_data(silent)
        verdict, self._last, self.max_delta_counter, self.no_new_or_repeated, self.sync_counter, \
            self.after_gap, lost = counter_check(data[1] & 0x0F, self._last, self.max_delta_counter,
                                                 self.no_new_or_repeated, self.sync_counter, self.after_gap,
                                                 self.max_delta_counter_init, self.sync_counter_init,
                                                 self.max_no_new_or_repeated_data)
        if lost:
            self.lost += lost
        return _VERDICTS[verdict]

    def no_new_data(self, cycles: int = 1) -> Verdict:
        """``cycles`` receive cycles without a frame: each widens the counter window by one."""
        self.silent_cycles += cycles
        self.max_delta_counter = min(self.max_delta_counter + cycles, COUNT_SATURATION)
        self.no_new_or_repeated = min(self.no_new_or_repeated + cycles, COUNT_SATURATION)
        return _NO_NEW_DATA

    def reset(self) -> None:
        """Start over after a gap (receive timeout; the sender may have restarted).

        The next new counter passes as INITIAL, whatever its jump, and is not counted
        as loss. A repeat of the last accepted counter is still rejected: a frozen
        sender must not pass after each timeout, so a restarted sender whose first
        counter repeats it is heard from its second.
        """
        self.after_gap = True
