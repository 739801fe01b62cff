"""How a rest-bus message is protected: an AUTOSAR E2E profile, or a plain rolling counter and checksum.

A message with the DBC's E2E attributes (``E2E_DataID``, ``E2E_Profile``) is sealed as
the contract's messages are (:func:`hydrahil.matrix.codec.build_protected`); a
``[rest_bus]`` entry may put any message in AUTOSAR profile 1 (or 2, 5) with a data ID
(the header's bytes are the protection's). Otherwise a signal that is the message's
counter (``SigType`` ``MessageCounter``, or its name matches the counter pattern)
counts up by one per frame, wrapping at its raw range, and a signal that is its checksum
(``SigType`` ``MessageChecksum``, or the checksum pattern) carries what the checksum
hook computes from the payload with the checksum at 0.
"""
from __future__ import annotations

import re
from collections.abc import Callable

from cantools.database.can import Database, Message, Signal

from hydrahil.errors import HookFailed
from hydrahil.matrix.codec import MessageCodec
from hydrahil.matrix.e2e_profiles import header_bits
from hydrahil.restbus.timing import attribute
from hydrahil.restbus.values import physical

#: Counter and checksum signals by name when the DBC's ``SigType`` does not say.
COUNTER_PATTERN = r"(?i)(counter|cnt|ctr)$"
CHECKSUM_PATTERN = r"(?i)(checksum|chksum|crc|chks)$"


def find_signal(database: Database, message: Message, sig_type: str, pattern: str) -> Signal | None:
    """The signal of ``message`` whose ``SigType`` is ``sig_type``, else the first whose name matches ``pattern``."""
    for signal in message.signals:
        if attribute(database, signal, "SigType") == sig_type and signal.dbc is not None \
                and "SigType" in signal.dbc.attributes:
            return signal
    matcher = re.compile(pattern)
    return next((s for s in message.signals if matcher.search(s.name)), None)


class PlainEncoder:
    """Encodes a message without E2E: its values, a rolling counter and a checksum hook's value.

    Parameters
    ----------
    message : cantools Message
    counter : Signal or None
        Counts up by one per frame from its start value, wrapping at its raw range.
    checksum : Signal or None
        Carries ``checksum_hook(data)``; None or no hook: sent at its value.
    checksum_hook : callable or None
        ``function(data: bytes) -> int`` over the payload with the checksum at raw 0.
    """

    protected = False
    profile = None

    def __init__(self, message: Message, counter: Signal | None = None, checksum: Signal | None = None,
                 checksum_hook: Callable[[bytes], int] | None = None):
        self.message = message
        self.counter = counter
        self.checksum = checksum if checksum_hook is not None else None
        self.checksum_hook = checksum_hook
        self.count = -1
        if counter is not None:
            raw_max = (2 ** counter.length - 1) if not counter.is_signed else (2 ** (counter.length - 1) - 1)
            if counter.maximum is not None and counter.scale:
                raw_max = min(raw_max, round((counter.maximum - counter.offset) / counter.scale))
            self.modulo = raw_max + 1

    @property
    def written(self) -> tuple[str, ...]:
        """Signals the protection writes (not taken from the values)."""
        return tuple(s.name for s in (self.counter, self.checksum) if s is not None)

    def reset(self) -> None:
        """The next frame's counter is the start value again."""
        self.count = -1

    def encode(self, values: dict[str, float]) -> bytes:
        """``values`` [DBC units] with the next counter and the checksum, as a payload."""
        data = dict(values)
        if self.counter is not None:
            if self.count < 0:
                start = values.get(self.counter.name, 0.0)
                self.count = round((start - self.counter.offset) / (self.counter.scale or 1)) % self.modulo
            else:
                self.count = (self.count + 1) % self.modulo
            data[self.counter.name] = physical(self.counter, self.count)
        if self.checksum is None:
            return bytes(self.message.encode(data, scaling=True, padding=False, strict=False))
        assert self.checksum_hook is not None, "a checksum signal is kept only with its hook"
        data[self.checksum.name] = physical(self.checksum, 0)
        payload = bytes(self.message.encode(data, scaling=True, padding=False, strict=False))
        try:
            value = self.checksum_hook(payload)
        except Exception as exc:  # the user's function
            raise HookFailed(f"checksum hook failed: {type(exc).__name__}: {exc}") from None
        if isinstance(value, bool) or not isinstance(value, int):
            raise HookFailed(f"checksum hook returned {value!r}, not an int")
        data[self.checksum.name] = physical(self.checksum, value)
        return bytes(self.message.encode(data, scaling=True, padding=False, strict=False))


class E2EEncoder:
    """Encodes a message in its AUTOSAR E2E profile (:class:`~hydrahil.matrix.codec.MessageCodec`)."""

    protected = True

    def __init__(self, codec: MessageCodec):
        self.codec = codec
        self.message = codec.message
        self.profile = codec.profile

    @property
    def written(self) -> tuple[str, ...]:
        """The E2E header's signals."""
        return self.codec.e2e_names

    def reset(self) -> None:
        """The next frame carries the first counter value again."""
        self.codec._counter = 0

    def encode(self, values: dict[str, float]) -> bytes:
        """``values`` [DBC units], saturated at their ranges, counted and sealed."""
        return self.codec.encode(values)

    def counter_of(self, payload: bytes | bytearray) -> int:
        """The alive counter a payload carries."""
        return self.codec.counter_of(payload)

    def protect(self, payload: bytearray, counter: int) -> None:
        """``counter`` and the CRC into ``payload``, in place."""
        self.codec.protect(payload, counter)


def profile_codec(message: Message, profile: int, data_id: int, data_id_mode: int = 0) -> MessageCodec:
    """A :class:`MessageCodec` of ``message`` in E2E ``profile`` with ``data_id``, whatever its DBC attributes."""
    header = [s.name for s in message.signals if s.byte_order == "little_endian"
              and s.start + s.length <= header_bits(profile, data_id_mode)]
    crc = header[0] if header else "crc"
    return MessageCodec(message, data_id, (message.cycle_time or 0) / 1000.0, crc, crc, profile=profile,
                        data_id_mode=data_id_mode)
