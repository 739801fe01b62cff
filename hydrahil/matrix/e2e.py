"""AUTOSAR E2E protection of a message: profile 1, 2 (the default), 4 or 5, chosen per message by the DBC.

The layouts and CRCs are :mod:`hydrahil.matrix.e2e_profiles`; profile 2 is the one the
CAN-matrix contract names (CRC-8 in byte 0, a 4-bit alive counter in the low nibble of
byte 1, one data ID per message: its DataIDList holds the same ID for every counter).

The receive side is the check state machine of the profile (AUTOSAR E2E library,
``E2E_P0xCheck``; legacy mapping of its status: INITIAL passes, SYNC does not). It is
run once per received frame, each a call with new data; the cycles of the message
that passed without a frame since the last one (from the receive times and the DBC
cycle time) are the calls without (:meth:`E2EReceiver.no_new_data`): each widens the
counter window of profiles 1 and 2 by one, as AUTOSAR's cyclic calls do. A frame of the wrong length or CRC
leaves the state untouched (it is no frame of the sender and must not widen the window
for the next one).
"""
from __future__ import annotations

from enum import Enum

from hydrahil.jit import jitable
from hydrahil.matrix.crc import CRC_TABLES
from hydrahil.matrix.e2e_profiles import MIN_LENGTH, counter_modulo, e2e_counter, e2e_intact, e2e_seal

#: Profile 2's alive counter modulo (:data:`hydrahil.matrix.e2e_profiles.COUNTER_MODULO` per profile).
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
def counter_check(profile: int, counter: int, last: int, max_delta: int, no_new: int, sync: int, after_gap: bool,
                  delta_init: int, sync_init: int, max_no_new: int) -> tuple[int, int, int, int, int, bool, int]:
    """The counter check of ``profile`` for one frame whose length and CRC passed.

    ``counter`` is the frame's alive counter, ``last`` the last accepted one (-1: none yet),
    ``max_delta``, ``no_new`` and ``sync`` AUTOSAR's MaxDeltaCounter,
    NoNewOrRepeatedDataCounter and SyncCounter, ``after_gap`` whether the receiver was
    reset; the last three arguments its configuration (:class:`E2EReceiver`). Returns
    ``(verdict, last, max_delta, no_new, sync, after_gap, lost)``: a ``V_*`` code, the new
    state and the counter values the frame skipped. Used by :meth:`E2EReceiver.check` and
    by the compiled loop (:mod:`hydrahil.sim.compiled`).

    Profiles 1 and 2 (``E2E_P01Check``, ``E2E_P02Check``): the window grows by one per
    check without a pass, a jump beyond it needs ``sync_init`` frames in sequence.
    Profiles 4 and 5 (``E2E_P04Check``, ``E2E_P05Check``): the window is
    ``delta_init`` (MaxDeltaCounter), and every frame with a right CRC becomes the
    reference of the next; a wrong sequence too only with ``sync_init`` > 0 (as
    AUTOSAR lays it down), else it is rejected and the reference kept, as in profile 2
    with SyncCounterInit 0, so that replayed old frames cannot put the sender out of
    step (the receive timeout resynchronises). The message cycles that passed in
    silence (:meth:`E2EReceiver.no_new_data`, from receive times) widen the window by as
    many frames as they may have lost. In every profile the first frame,
    and the first new counter after :meth:`E2EReceiver.reset`, pass as INITIAL.
    """
    if last < 0 or (after_gap and counter != last):
        return V_INITIAL, counter, delta_init, 0, 0, False, 0
    delta = (counter - last) % counter_modulo(profile)
    if profile == 4 or profile == 5:
        if delta == 0:
            return V_REPEATED, last, max_delta, no_new, sync, after_gap, 0
        if delta == 1:
            return V_OK, counter, delta_init, 0, sync, after_gap, 0
        if delta > max_delta:  # AUTOSAR takes the counter as the next reference: with sync_init > 0 only
            return V_WRONG_SEQUENCE, counter if sync_init > 0 else last, delta_init if sync_init > 0 else max_delta, \
                no_new, sync, after_gap, 0
        return V_SOME_LOST, counter, delta_init, 0, sync, after_gap, delta - 1
    window = max_delta
    if window < COUNT_SATURATION:
        window += 1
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


def protect(payload: bytearray, counter: int, data_id: int, profile: int = 2, data_id_mode: int = 0) -> None:
    """Write ``counter``, the CRC and the other E2E header fields of ``profile`` into ``payload``, in place."""
    assert len(payload) >= MIN_LENGTH[profile], f"a profile-{profile} payload holds at least its E2E header"
    sealed = e2e_seal(profile, int.from_bytes(payload, "little"), len(payload), counter, data_id, data_id_mode,
                      CRC_TABLES)
    payload[:] = sealed.to_bytes(len(payload), "little")


class E2EReceiver:
    """Receive-side state of one message: length, CRC and the counter check of its E2E profile.

    Parameters
    ----------
    data_id : int
        E2E data ID (0..255 for profile 2, 16 bits for 1 and 5, 32 bits for 4).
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
    profile : int
        AUTOSAR E2E profile: 1, 2, 4 or 5 (:mod:`hydrahil.matrix.e2e_profiles`); for 4
        and 5 ``max_delta_counter_init`` is MaxDeltaCounter.
    data_id_mode : int
        Profile 1's data ID mode (``DATA_ID_*`` of :mod:`hydrahil.matrix.e2e_profiles`).

    ``lost`` counts the counter values skipped by passing frames, ``silent_cycles`` the
    message cycles that passed without a frame.
    """

    __slots__ = (
        "_holds_header",
        "_last",
        "after_gap",
        "cycle_s",
        "data_id",
        "data_id_mode",
        "last_heard",
        "length",
        "lost",
        "max_delta_counter",
        "max_delta_counter_init",
        "max_no_new_or_repeated_data",
        "no_new_or_repeated",
        "profile",
        "silent_cycles",
        "sync_counter",
        "sync_counter_init",
    )

    def __init__(self, data_id: int, length: int, cycle_s: float = 0.0,
                 max_delta_counter_init: int = MAX_DELTA_COUNTER_INIT,
                 sync_counter_init: int = SYNC_COUNTER_INIT,
                 max_no_new_or_repeated_data: int = MAX_NO_NEW_OR_REPEATED_DATA, profile: int = 2,
                 data_id_mode: int = 0):
        self.profile = profile
        self.data_id_mode = data_id_mode
        self.data_id = data_id
        self.length = length
        #: A frame of this length has room for the profile's E2E header (else none can pass its CRC).
        self._holds_header = length >= MIN_LENGTH[profile]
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
        if not self._holds_header:
            return _CRC
        payload = int.from_bytes(data, "little")
        if not e2e_intact(self.profile, payload, self.length, self.data_id, self.data_id_mode, CRC_TABLES):
            return _CRC
        if now is not None and self.cycle_s > 0.0:
            last_heard, self.last_heard = self.last_heard, now
            if last_heard is not None:
                silent = silent_cycles(now, last_heard, self.cycle_s)
                if silent > 0:
                    self.no_new_data(silent)
        verdict, self._last, self.max_delta_counter, self.no_new_or_repeated, self.sync_counter, \
            self.after_gap, lost = counter_check(self.profile, e2e_counter(self.profile, payload), self._last, self.max_delta_counter,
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
