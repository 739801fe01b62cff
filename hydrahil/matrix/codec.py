"""Codec of a CAN matrix: built once from the DBC, lean per frame.

Physical values are saturated at the DBC range (never wrapped; each saturation is
counted) and quantised by the DBC scaling (cantools rounds to the nearest raw value).
Sent frames get the E2E counter and CRC of their message's profile (``E2E_Profile``:
1, 2, 4 or 5; 2 where the DBC says nothing); received frames are checked for length,
CRC and counter and are rejected (counted, never decoded) when one fails.

Per frame the work is done by functions precompiled once per message from its cantools
Message (:mod:`hydrahil.matrix.compiled_codec`), bit-exact with cantools; a message the
precompiled path does not support (multiplexed signals, containers, unusual
conversions, ...) keeps the cantools path (``MessageCodec.fallback_reason`` says why).
"""
from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, cast

import cantools
from cantools.database.can import Database, Message, Signal

from hydrahil.errors import DbcError, NonFiniteSignal, Unsupported
from hydrahil.matrix.compiled_codec import compile_message
from hydrahil.matrix.e2e import (
    COUNT_SATURATION,
    MAX_DELTA_COUNTER_INIT,
    MAX_NO_NEW_OR_REPEATED_DATA,
    PASSING,
    REJECTING,
    SYNC_COUNTER_INIT,
    E2EReceiver,
    Verdict,
    protect,
)
from hydrahil.matrix.e2e_profiles import (
    COUNTER_MODULO,
    DATA_ID_LIMIT,
    DATA_ID_MODES,
    HEADER_BITS,
    MIN_LENGTH,
    PROFILES,
    e2e_counter,
    header_bits,
)

DATA_ID_ATTRIBUTE = "E2E_DataID"
#: The message's AUTOSAR E2E profile (1, 2, 4 or 5); profile 2 where neither message nor DBC sets it.
PROFILE_ATTRIBUTE = "E2E_Profile"
DEFAULT_PROFILE = 2
#: Profiles 4 and 5: AUTOSAR's MaxDeltaCounter; default ``E2E_MaxDeltaCounterInit`` + 1.
MAX_DELTA_ATTRIBUTE = "E2E_MaxDeltaCounter"
#: Profile 1's data ID mode: 0 both, 1 alt, 2 low, 3 nibble (or those names); default both.
DATA_ID_MODE_ATTRIBUTE = "E2E_DataIDMode"
#: Profile-2 check configuration: DBC attribute -> (:class:`E2EReceiver` argument, default
#: when neither the message nor the DBC's ``BA_DEF_DEF_`` sets it).
CHECK_ATTRIBUTES = {"E2E_MaxDeltaCounterInit": ("max_delta_counter_init", MAX_DELTA_COUNTER_INIT),
                    "E2E_SyncCounterInit": ("sync_counter_init", SYNC_COUNTER_INIT),
                    "E2E_MaxNoNewOrRepeatedData": ("max_no_new_or_repeated_data", MAX_NO_NEW_OR_REPEATED_DATA)}
#: Largest DBC file loaded [bytes]; the largest real matrices are a few MiB.
DBC_SIZE_LIMIT = 8 * 1024 * 1024


def load_database(path: str | Path) -> cantools.database.can.Database:
    """Load a DBC; any problem with the file as a whole becomes a one-line :class:`DbcError`.

    It loads non-strict: cantools' strict check (signals that overlap or do not fit their
    message) is made per message by :func:`broken_messages`, and a codec refuses to build
    a message that fails it. A range ``[0|0]`` (min == max == 0) is no range
    (None), as cantools reads the literal ``[0|0]``.
    """
    path = Path(path)
    if not path.is_file():
        raise DbcError(f"DBC file not found: {path}")
    if path.stat().st_size > DBC_SIZE_LIMIT:
        raise DbcError(f"cannot load DBC {path}: larger than {DBC_SIZE_LIMIT // 2**20} MiB")
    warnings = _WarningsOf("cantools")
    try:
        with warnings:  # non-strict: cantools' strict check is per message (broken_messages)
            database = cantools.database.load_file(str(path), database_format="dbc", strict=False)
    except Exception as exc:  # cantools raises several unrelated types
        raise DbcError(f"cannot load DBC {path}: {cantools_text(exc)}") from None
    assert isinstance(database, cantools.database.can.Database), "database_format='dbc' loads a CAN database"
    if warnings.messages:  # duplicate names or frame IDs: the matrix is ambiguous
        raise DbcError(f"cannot load DBC {path}: {warnings.messages[0]}")
    for message in database.messages:
        for signal in message.signals:
            if signal.minimum == signal.maximum == 0:
                signal.minimum = signal.maximum = None
    return database


def cantools_text(exc: BaseException) -> str:
    """cantools' error text whole on one line: its lines joined, an open quote closed."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    text = " ".join(lines) or type(exc).__name__
    return text + '"' if text.count('"') % 2 else text


def non_strict_warning(name: str, reason: str) -> str:
    """The ``warning:`` text of a message that fails cantools' strict check (``reason``, cantools' text)."""
    return f"message {name} fails cantools' strict check, loaded non-strict: {reason}"


def broken_messages(database: Database) -> dict[str, str]:
    """Message name -> cantools' strict-check error of each message that fails it (overlapping
    signals, a signal beyond the message's length); empty for a DBC that passes it whole."""
    broken = {}
    for message in database.messages:
        try:
            message.refresh(strict=True)
        except Exception as exc:  # cantools.database.errors.Error, raised per message
            broken[message.name] = cantools_text(exc)
    return broken


class _WarningsOf(logging.Handler):
    """Collects the warnings of one logger while in a ``with`` block (instead of printing them)."""

    def __init__(self, name: str):
        super().__init__(logging.WARNING)
        self.logger = logging.getLogger(name)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())

    def __enter__(self):
        self.logger.addHandler(self)
        self._propagate, self.logger.propagate = self.logger.propagate, False

    def __exit__(self, *exc):
        self.logger.removeHandler(self)
        self.logger.propagate = self._propagate


def _attribute(database: Database, message: Message, name: str) -> Any:
    """The message's value of attribute ``name``, else the DBC's default (``BA_DEF_DEF_``), else None."""
    attributes = message.dbc.attributes if message.dbc is not None else {}
    if name in attributes:
        return attributes[name].value
    definitions = database.dbc.attribute_definitions if database.dbc is not None else {}
    return definitions[name].default_value if name in definitions else None


def e2e_data_id(database: Database, message: Message) -> Any:
    """The message's ``E2E_DataID`` (its own or the DBC's default), None when the DBC gives none."""
    return _attribute(database, message, DATA_ID_ATTRIBUTE)


def saturated(message_name: str, limits: Iterable[tuple[str, float | None, float | None]], values: dict[str, float], saturations: Counter) -> dict[str, float]:
    """``values`` of the signals in ``limits`` ((name, low, high), DBC units) saturated at their range.

    Each saturation is counted in ``saturations``; a NaN or infinite value is a
    :class:`NonFiniteSignal`.
    """
    data = {}
    for name, low, high in limits:
        value = values[name]
        if not math.isfinite(value):
            raise NonFiniteSignal(f"{message_name}.{name} is {value}")
        if low is not None and value < low:
            value = low
            saturations[name] += 1
        elif high is not None and value > high:
            value = high
            saturations[name] += 1
        data[name] = value
    return data


def _find_signal(message: Message, start: int, length: int) -> Signal | None:
    for signal in message.signals:
        if signal.start == start and signal.length == length and signal.byte_order == "little_endian":
            return signal
    return None


@dataclass
class MessageCodec:
    """Encode and check/decode one protected message.

    Attributes
    ----------
    message : cantools Message
    data_id : int
        E2E data ID.
    cycle_s : float
        Cycle time (cantools' ``Message.cycle_time``: ``GenMsgCycleTime`` or its DBC
        default) [s]; 0 when the message is not cyclic.
    check_config : dict
        Check configuration, keyword arguments of :class:`E2EReceiver`.
    profile : int
        AUTOSAR E2E profile (1, 2, 4 or 5).
    data_id_mode : int
        Profile 1's data ID mode (``DATA_ID_*`` of :mod:`hydrahil.matrix.e2e_profiles`).
    fallback_reason : str or None
        None when encode/decode use the precompiled path, else why the message keeps
        cantools' generic path (same results, several times slower).
    """

    #: Whether frames carry E2E protection (a :class:`PlainMessageCodec` does not).
    protected: ClassVar[bool] = True

    message: Message
    data_id: int
    cycle_s: float
    crc_name: str
    counter_name: str
    check_config: dict = field(default_factory=dict)
    saturations: Counter = field(default_factory=Counter)
    profile: int = DEFAULT_PROFILE
    data_id_mode: int = 0

    def __post_init__(self):
        self.frame_id = self.message.frame_id
        self.name = self.message.name
        self.length = self.message.length
        self.is_extended_id = self.message.is_extended_frame
        self.is_fd = self.message.is_fd
        self._counter = 0
        self._modulo = COUNTER_MODULO[self.profile]
        #: Signals of the E2E header (counter, CRC, ...): written by the protection, not from values.
        self.e2e_names = tuple(s.name for s in self.message.signals if _in_header(s, header_bits(self.profile, self.data_id_mode)))
        self._limits = [(s.name, s.minimum, s.maximum) for s in self.message.signals if s.name not in self.e2e_names]
        self.signal_names = tuple(name for name, _, _ in self._limits)
        self._fast_encode = self._fast_decode = None
        self.fallback_reason = None
        try:
            compiled = compile_message(self.message, self.e2e_names, NonFiniteSignal, self._encode_clipped,
                                       self.profile, self.data_id_mode)
        except Unsupported as exc:
            self.fallback_reason = str(exc)
        else:
            self._fast_encode, self._fast_decode = compiled.encode, compiled.decode

    def encode(self, values: dict[str, float]) -> bytes:
        """Saturate, quantise, count and protect ``values`` [DBC units] into a payload."""
        if self._fast_encode is None:
            return self._encode_cantools(values)
        counter = (self._counter + 1) % self._modulo
        payload = self._fast_encode(values, counter, self.data_id, self.saturations)
        self._counter = counter
        return payload

    def _encode_clipped(self, clipped: dict[str, float], counter: int) -> bytes:
        """cantools path for already saturated values (a raw value overflows its field)."""
        data = {**dict.fromkeys(self.e2e_names, 0), **clipped}
        payload = bytearray(self.message.encode(data, scaling=True, strict=True))
        self.protect(payload, counter)
        return bytes(payload)

    def _encode_cantools(self, values: dict[str, float]) -> bytes:
        """The generic path: cantools encode and protect."""
        data = {**dict.fromkeys(self.e2e_names, 0), **saturated(self.name, self._limits, values, self.saturations)}
        payload = bytearray(self.message.encode(data, scaling=True, strict=True))
        self._counter = (self._counter + 1) % self._modulo
        self.protect(payload, self._counter)
        return bytes(payload)

    def protect(self, payload: bytearray, counter: int) -> None:
        """Write ``counter`` and the CRC (the whole E2E header of the profile) into ``payload``, in place."""
        protect(payload, counter, self.data_id, self.profile, self.data_id_mode)

    def counter_of(self, payload: bytes | bytearray) -> int:
        """The alive counter a payload of this message carries."""
        return e2e_counter(self.profile, int.from_bytes(payload, "little"))

    def receiver(self) -> E2EReceiver:
        """A fresh receive-side E2E state for this message."""
        return E2EReceiver(self.data_id, self.length, self.cycle_s, **self.check_config, profile=self.profile,
                           data_id_mode=self.data_id_mode)

    def decode(self, data: bytes | bytearray) -> dict[str, float]:
        """Decode an already checked payload into physical values [DBC units]."""
        if self._fast_decode is not None and len(data) == self.length:
            return self._fast_decode(data)
        # decode_choices=False, scaling=True: every value is a number (cantools types it wider)
        return cast("dict[str, float]", self.message.decode(bytes(data), decode_choices=False, scaling=True))


class PlainMessageCodec(MessageCodec):
    """Encode and decode one message the DBC does not protect (no E2E attributes).

    Values are saturated at the DBC range and quantised as for a protected message;
    received frames are checked for length only (:class:`LengthCheck`), so a silent
    or frozen sender shows only as a receive timeout.

    Parameters
    ----------
    message : cantools Message
    cycle_s : float
        Cycle time [s]; 0 when the message is not cyclic.
    """

    protected: ClassVar[bool] = False

    def __init__(self, message: Message, cycle_s: float):
        self.message = message
        self.cycle_s = cycle_s
        self.check_config = {}
        self.saturations = Counter()
        self.frame_id = message.frame_id
        self.name = message.name
        self.length = message.length
        self.is_extended_id = message.is_extended_frame
        self.is_fd = message.is_fd
        self._limits = [(s.name, s.minimum, s.maximum) for s in message.signals]
        self.signal_names = tuple(name for name, _, _ in self._limits)
        self._fast_encode = self._fast_decode = None
        self.fallback_reason = "unprotected message: cantools path"
        self.e2e_names = ()

    def encode(self, values: dict[str, float]) -> bytes:
        """Saturate and quantise ``values`` [DBC units] into a payload."""
        return self.message.encode(saturated(self.name, self._limits, values, self.saturations),
                                   scaling=True, strict=True)

    def receiver(self) -> LengthCheck:  # type: ignore[override]
        """A fresh receive-side check (length only)."""
        return LengthCheck(self.length)


class LengthCheck:
    """Receive check of an unprotected message: the DLC only (nothing counted lost)."""

    lost = 0
    silent_cycles = 0

    def __init__(self, length: int):
        self.length = length

    def check(self, data: bytes, now: float | None = None) -> Verdict:
        """``OK`` for a payload of the DBC length, else ``LENGTH``."""
        return Verdict.OK if len(data) == self.length else Verdict.LENGTH

    def reset(self) -> None:
        """Nothing to resynchronise."""


def _in_header(signal: Signal, header_bits: int) -> bool:
    """Whether ``signal`` lies wholly in the first ``header_bits`` bits (bytes, for a big-endian one)."""
    if signal.byte_order == "little_endian":
        return signal.start + signal.length <= header_bits
    msb = 8 * (signal.start // 8) + (7 - signal.start % 8)  # network bit number
    return msb + signal.length <= header_bits


def _profile_of(database: Database, message: Message, where: str) -> tuple[int, int]:
    """The message's E2E profile and profile-1 data ID mode from the DBC (defaults: 2, both)."""
    profile = _attribute(database, message, PROFILE_ATTRIBUTE)
    profile = DEFAULT_PROFILE if profile is None else profile
    try:
        profile = int(profile)
    except (TypeError, ValueError):
        profile = -1
    if profile not in PROFILES:
        raise DbcError(f"{where}: {PROFILE_ATTRIBUTE} {_attribute(database, message, PROFILE_ATTRIBUTE)!r} "
                       f"is no E2E profile hydrahil speaks ({', '.join(map(str, PROFILES))})")
    mode = _attribute(database, message, DATA_ID_MODE_ATTRIBUTE)
    if mode is None or profile != 1:
        return profile, 0
    names = {str(v): v for v in DATA_ID_MODES.values()} | DATA_ID_MODES
    if str(mode).strip().lower() not in names:
        raise DbcError(f"{where}: {DATA_ID_MODE_ATTRIBUTE} {mode!r} is none of {', '.join(DATA_ID_MODES)} (0..3)")
    return profile, names[str(mode).strip().lower()]


#: Per profile: (start bit, bits) of the CRC and the counter signal the DBC must hold (little-endian).
_E2E_SIGNALS = {1: ((0, 8), (8, 4)), 2: ((0, 8), (8, 4)), 5: ((0, 16), (16, 8))}
_LAYOUTS = {1: "CRC in byte 0, counter in the low nibble of byte 1",
            2: "CRC in byte 0, counter in the low nibble of byte 1",
            4: "length, counter, data ID and CRC in bytes 0-11", 5: "CRC in bytes 0-1, counter in byte 2"}


def build_protected(database: Database, message: Message, dbc_name: str) -> MessageCodec:
    """The E2E codec of ``message`` in its profile; a :class:`DbcError` when its attributes or layout are incomplete."""
    cycle_ms = message.cycle_time or 0
    data_id = _attribute(database, message, DATA_ID_ATTRIBUTE)
    where = f"{dbc_name}: message {message.name}"
    profile, data_id_mode = _profile_of(database, message, where)
    if profile == 4:
        header = [s for s in message.signals if _in_header(s, HEADER_BITS[4])]
        crc, counter = (header[0], header[-1]) if header else (None, None)
    else:
        (crc_start, crc_bits), (counter_start, counter_bits) = _E2E_SIGNALS[profile]
        crc, counter = _find_signal(message, crc_start, crc_bits), _find_signal(message, counter_start, counter_bits)
    if data_id is None:
        raise DbcError(f"{where} has no {DATA_ID_ATTRIBUTE} attribute (E2E profile {profile} required)")
    if crc is None or counter is None:
        raise DbcError(f"{where} lacks the E2E layout of profile {profile} ({_LAYOUTS[profile]})")
    if message.length < MIN_LENGTH[profile]:
        raise DbcError(f"{where} is shorter than the {MIN_LENGTH[profile]} bytes E2E profile {profile} needs")
    capacity = 64 if message.is_fd else 8
    if message.length > capacity:
        raise DbcError(f"{where} has {message.length} bytes, more than its frame carries ({capacity})")
    if not 0 <= int(data_id) <= DATA_ID_LIMIT[profile]:
        kind = "a byte" if DATA_ID_LIMIT[profile] == 0xFF else f"{DATA_ID_LIMIT[profile].bit_length()} bits"
        raise DbcError(f"{where}: {DATA_ID_ATTRIBUTE} {data_id} is not {kind} (0..{DATA_ID_LIMIT[profile]})")
    check_config = {}
    for name, (argument, default) in CHECK_ATTRIBUTES.items():
        value = _attribute(database, message, name)
        value = default if value is None else value
        if not 0 <= int(value) <= COUNT_SATURATION:
            raise DbcError(f"{where}: {name} {value} is not a counter step (0..{COUNT_SATURATION})")
        check_config[argument] = int(value)
    if profile in (4, 5):
        # the first check of profile 2 tolerates MaxDeltaCounterInit + 1: so does MaxDeltaCounter by default
        value = _attribute(database, message, MAX_DELTA_ATTRIBUTE)
        value = check_config["max_delta_counter_init"] + 1 if value is None else value
        if not 1 <= int(value) <= COUNTER_MODULO[profile] - 1:
            raise DbcError(f"{where}: {MAX_DELTA_ATTRIBUTE} {value} is not a counter step "
                           f"(1..{COUNTER_MODULO[profile] - 1})")
        check_config["max_delta_counter_init"] = int(value)
    return MessageCodec(message, int(data_id), cycle_ms / 1000.0, crc.name, counter.name, check_config,
                        profile=profile, data_id_mode=data_id_mode)


class MatrixCodec:
    """The messages of one DBC, built once.

    Parameters
    ----------
    path : str or Path
        The DBC file.
    database : cantools Database, optional
        Already loaded from ``path``.
    messages : iterable of str, optional
        Build only these messages (default: all).
    allow_unprotected : bool
        Build a message without an ``E2E_DataID`` as a :class:`PlainMessageCodec`
        (staleness by timeout only) instead of refusing the DBC. A message that has
        the attribute must still have the whole layout of its profile.

    A message built that fails cantools' strict check (:func:`broken_messages`) is refused.
    """

    def __init__(self, path: str | Path, database: Database | None = None, messages: Iterable[str] | None = None,
                 allow_unprotected: bool = False):
        self.path = Path(path)
        self.database = load_database(self.path) if database is None else database
        self.by_name: dict[str, MessageCodec] = {}
        #: Keyed by (frame ID, extended): a 29-bit ID is another frame than the same 11-bit one.
        self.by_id: dict[tuple[int, bool], MessageCodec] = {}
        wanted = None if messages is None else set(messages)
        broken = broken_messages(self.database)
        for message in self.database.messages:
            if wanted is not None and message.name not in wanted:
                continue
            if message.name in broken:
                raise DbcError(f"{self.path.name}: message {message.name} fails cantools' strict check: "
                               f"{broken[message.name]}")
            if allow_unprotected and e2e_data_id(self.database, message) is None:
                codec: MessageCodec = PlainMessageCodec(message, (message.cycle_time or 0) / 1000.0)
            else:
                codec = build_protected(self.database, message, self.path.name)
            self.by_name[message.name] = codec
            self.by_id[message.frame_id, codec.is_extended_id] = codec

    @property
    def unprotected(self) -> tuple[str, ...]:
        """Messages built without E2E protection (their staleness is judged by timeout only)."""
        return tuple(name for name, codec in self.by_name.items() if not codec.protected)

    def message_for_signal(self, signal: str) -> MessageCodec:
        """The message codec that carries ``signal``."""
        for codec in self.by_name.values():
            if signal in codec.signal_names:
                return codec
        raise DbcError(f"{self.path.name}: no message carries signal {signal}")

    def signal(self, name: str) -> Signal:
        """The cantools Signal called ``name``."""
        codec = self.message_for_signal(name)
        return codec.message.get_signal_by_name(name)


class FrameInbox:
    """Receive side of a node: E2E-checks frames of the messages it listens to.

    ``accept`` returns the decoded values of a valid frame, or None for a frame that is
    not for this node (another ID, or the same ID in the other format: ``foreign``) or
    that failed a check. ``rejected`` counts the failures and ``passed`` the accepted
    frames, both by verdict value (:class:`~hydrahil.matrix.e2e.Verdict`).
    """

    def __init__(self, codecs: list[MessageCodec]):
        self._entries = {(c.frame_id, c.is_extended_id): (c, c.receiver()) for c in codecs}
        # frames per verdict, counted in a plain dict: a Counter's item updates take the slow
        # path of a dict subclass (0.4 us more per frame)
        self._verdicts = {v: 0 for v in (*PASSING, *REJECTING)}
        self.foreign = 0

    def accept(self, frame_id: int, is_extended_id: bool, data: bytes | bytearray,
               now: float | None = None) -> tuple[MessageCodec, dict[str, float]] | None:
        """Check and decode one frame received at ``now`` [s]; None when foreign or rejected.

        The receive times let message cycles that passed without a frame widen the
        counter window (:class:`~hydrahil.matrix.e2e.E2EReceiver`).
        """
        entry = self._entries.get((frame_id, is_extended_id))
        if entry is None:
            self.foreign += 1
            return None
        codec, receiver = entry
        verdict = receiver.check(data, now)
        self._verdicts[verdict] += 1
        if verdict in _PASSING:
            return codec, codec.decode(data)
        return None

    @property
    def passed(self) -> Counter:
        """Accepted frames so far by verdict (``ok``, ``ok_some_lost``, ``initial``)."""
        return Counter({v: self._verdicts[v] for v in PASSING})

    @property
    def rejected(self) -> Counter:
        """Rejected frames so far by verdict (``crc``, ``counter``, ``length``, ...)."""
        return Counter({v: self._verdicts[v] for v in REJECTING})

    @property
    def accepted(self) -> int:
        """Frames that passed the E2E check."""
        return sum(self._verdicts[v] for v in PASSING)

    @property
    def lost(self) -> int:
        """Frames missed according to alive-counter jumps."""
        return sum(receiver.lost for _, receiver in self._entries.values())

    @property
    def no_new_data(self) -> int:
        """Message cycles that passed without a frame (NONEWDATA), by receive times."""
        return sum(receiver.silent_cycles for _, receiver in self._entries.values())

    def reset_counters(self) -> None:
        """After a receive timeout: the next new counter passes (:meth:`E2EReceiver.reset`)."""
        for _, receiver in self._entries.values():
            receiver.reset()


_PASSING = PASSING  # a module global: no attribute lookup per frame
