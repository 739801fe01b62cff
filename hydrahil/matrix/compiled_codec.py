"""Precompiled per-message pack/unpack (the E2E header is :func:`hydrahil.matrix.e2e_profiles.e2e_seal`'s).

cantools' generic path (signal dicts through ``bitstruct``, a range check per signal)
and ``crccheck``'s bit-by-bit CRC cost tens of microseconds per frame, which bounds the
lockstep speed. Here each message is compiled ONCE into two straight-line Python
functions built from its cantools ``Message``:

* the encoder reads, refuses non-finite, saturates and counts every signal (in DBC
  order), quantises each value with exactly the arithmetic of its cantools conversion
  (``numeric_scaled_to_raw``: the divmod trick of ``LinearIntegerConversion``, then
  ``round()`` with Python's banker's rounding), ORs the raw fields into one ``int``,
  seals it (alive counter and CRC of the message's E2E profile) and returns the payload;
* the decoder takes ``int.from_bytes`` of the payload, masks/shifts/sign-extends each
  field (IEEE float32/float64 through ``struct``) and scales it with cantools'
  ``raw_to_scaled`` arithmetic, so the values equal (same type, same bits) those of
  ``Message.decode(data, decode_choices=False, scaling=True)``.

Both byte orders (little-endian "Intel" and big-endian "Motorola"), signed and
unsigned integers and float32/float64 signals are supported. A raw value that does
not fit its field (or a float32 overflow) is handed to a callback on the cantools
path, which fails (or packs) exactly as cantools does. :func:`compile_message` raises
:class:`Unsupported` for anything else (multiplexed signals, containers, other
conversion types, overlapping or out-of-frame fields, other float widths); the caller
then keeps the cantools path for that message. ``tests/matrix/test_fast_codec.py`` checks
every message of every DBC in ``dbc/`` and of its variants bit-exact against cantools.

Twin: the compiled lockstep loop packs and unpacks with its own table-driven functions
(``encode`` and ``decode`` of :mod:`hydrahil.sim.compiled.codec`, little-endian
integer fields only). Run per frame from Python, as the node engine would call a shared
kernel, they cost 8.6 us to encode and 2.4 us to decode a command frame against 0.8 and
0.3 us here, so this arithmetic is written twice; ``tests/sim/test_compiled_lockstep.py``
keeps the two equal to the bit.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cantools.database.can import Message, Signal
from cantools.database.conversion import (
    BaseConversion,
    IdentityConversion,
    LinearConversion,
    LinearIntegerConversion,
    NamedSignalConversion,
)

from hydrahil.errors import Unsupported
from hydrahil.matrix.crc import CRC_TABLES
from hydrahil.matrix.e2e_profiles import e2e_seal


@dataclass(frozen=True)
class _Field:
    index: int
    name: str
    kind: str          # "u", "s" or "f" (bitstruct's letters, as cantools chooses them)
    length: int
    big_endian: bool
    shift: int         # of its LSB in the payload int of its own byte order (int.from_bytes)
    conversion: BaseConversion  # the numeric conversion (choices stripped)

    @property
    def mask(self) -> int:
        return (1 << self.length) - 1


def _numeric_conversion(signal: Signal) -> BaseConversion:
    conversion: BaseConversion | None = signal.conversion
    if type(conversion) is NamedSignalConversion:
        # the conversion its numeric_scaled_to_raw and raw_to_scaled(decode_choices=False) use
        conversion = getattr(conversion, "_conversion", None)
    if conversion is None or type(conversion) not in (IdentityConversion, LinearIntegerConversion, LinearConversion):
        raise Unsupported(f"signal {signal.name}: conversion {type(signal.conversion).__name__}")
    return conversion


def _fields(message: Message) -> list[_Field]:
    if getattr(message, "is_container", False):
        raise Unsupported("container message")
    length = message.length
    total = 8 * length
    used = 0
    fields = []
    for index, signal in enumerate(message.signals):
        if signal.is_multiplexer or signal.multiplexer_ids is not None:
            raise Unsupported(f"multiplexed signal {signal.name}")
        conversion = _numeric_conversion(signal)
        n = signal.length
        if n < 1:
            raise Unsupported(f"signal {signal.name} has length {n}")
        if conversion.is_float:
            if n not in (32, 64):
                raise Unsupported(f"float signal {signal.name} of {n} bits")
            kind = "f"
        else:
            kind = "s" if signal.is_signed else "u"
        if signal.byte_order == "little_endian":
            big, shift = False, signal.start
            bits = ((1 << n) - 1) << shift if shift >= 0 else 0
        elif signal.byte_order == "big_endian":
            msb = 8 * (signal.start // 8) + (7 - signal.start % 8)  # network bit number
            big, shift = True, total - (msb + n)  # in the big-endian payload int
            bits = 0 if shift < 0 else int.from_bytes(
                (((1 << n) - 1) << shift).to_bytes(length, "big"), "little")
        else:
            raise Unsupported(f"signal {signal.name}: byte order {signal.byte_order}")
        if shift < 0 or bits >> total:
            raise Unsupported(f"signal {signal.name} lies outside the {length}-byte frame")
        if used & bits:
            raise Unsupported(f"signal {signal.name} overlaps another one")
        used |= bits
        fields.append(_Field(index, signal.name, kind, n, big, shift, conversion))
    return fields


def _raw_range(field: _Field) -> tuple[int, int]:
    if field.kind == "s":
        return -(1 << (field.length - 1)), (1 << (field.length - 1)) - 1
    return 0, field.mask


def _fits(field: _Field, raw: Any) -> bool:
    if field.kind == "f":
        if field.length == 32:
            try:
                struct.pack("<f", raw)
            except (OverflowError, struct.error, TypeError):
                return False
        return True
    low, high = _raw_range(field)
    return isinstance(raw, int) and low <= raw <= high


def _is_zero(number: Any) -> bool:
    return type(number) in (int, float) and number == 0


def _quantise_lines(field: _Field, v: str, r: str, c: str) -> list[str]:
    """Lines setting ``r`` to ``numeric_scaled_to_raw(v)`` of the field's conversion."""
    conversion = field.conversion
    # ``v - 0`` is ``v`` itself for the finite ints and floats that get here (-0.0 - 0 is -0.0)
    shifted = v if _is_zero(conversion.offset) else f"({v} - {c}o)"
    if type(conversion) is IdentityConversion:
        return [f"{r} = {v}" if conversion.is_float else f"{r} = _round({v})"]
    if type(conversion) is LinearIntegerConversion:
        return [f"{r} = {shifted}",
                f"_q, _m = _divmod({r}, {c}s)",
                f"if _m == 0: {r} = _q",
                f"else: {r} /= {c}s",
                f"{r} = _round({r})"]
    if conversion.is_float:
        return [f"{r} = {shifted} / {c}s"]
    return [f"{r} = _round({shifted} / {c}s)"]


def _scaled_expression(field: _Field, raw: str, c: str) -> str:
    """``raw_to_scaled(raw)`` of the field's conversion as an expression."""
    conversion = field.conversion
    if type(conversion) is IdentityConversion:
        return raw
    # an int raw times a positive scale is never -0.0, so adding a zero offset changes nothing
    if field.kind != "f" and _is_zero(conversion.offset) and conversion.scale > 0:
        return f"{raw} * {c}s"
    return f"{raw} * {c}s + {c}o"


@dataclass
class CompiledMessage:
    """The precompiled functions of one message, with their generated source.

    ``encode(values, counter, data_id, saturations) -> bytes`` and
    ``decode(data) -> dict`` (``data`` of exactly the message length).
    """

    encode: Callable
    decode: Callable
    source: str


def compile_message(message: Message, e2e_names: tuple[str, ...], non_finite: type[Exception],
                    overflow: Callable, profile: int = 2, data_id_mode: int = 0) -> CompiledMessage:
    """Compile the encoder and decoder of ``message`` (a cantools Message).

    ``e2e_names`` are the signals of the E2E header of ``profile`` (CRC, alive counter, ...):
    not read from the values, encoded as 0 and then overwritten like
    :func:`hydrahil.matrix.e2e.protect` does. ``non_finite`` is raised for NaN/inf values;
    ``overflow(clipped_values, counter)`` is returned from when a raw value does not fit
    its field. Raises :class:`Unsupported` when the message needs the cantools path.
    """
    fields = _fields(message)
    length = message.length
    namespace: dict[str, Any] = {"_round": round, "_divmod": divmod, "_isfinite": math.isfinite,
                 "_from_bytes": int.from_bytes, "_seal": e2e_seal, "_tables": CRC_TABLES,
                 "_NonFinite": non_finite, "_overflow": overflow,
                 "_pack_f": struct.Struct("<f").pack, "_pack_d": struct.Struct("<d").pack,
                 "_unpack_f": struct.Struct("<f").unpack, "_unpack_d": struct.Struct("<d").unpack}
    for f in fields:
        namespace[f"_c{f.index}s"] = f.conversion.scale
        namespace[f"_c{f.index}o"] = f.conversion.offset
    by_name = {f.name: f for f in fields}
    for name in e2e_names:  # their 0 is overwritten by counter and CRC but must be packable
        field = by_name[name]
        if not _fits(field, field.conversion.numeric_scaled_to_raw(0)):
            raise Unsupported(f"E2E signal {name} cannot encode 0")
    payload_fields = [f for f in fields if f.name not in e2e_names]
    any_big = any(f.big_endian for f in fields)

    enc = ["def encode(values, counter, data_id, saturations):"]
    for f in payload_fields:  # 1) read, refuse non-finite, saturate (as the cantools path did)
        i, signal = f.index, message.signals[f.index]
        v = f"v{i}"
        namespace[f"_lo{i}"], namespace[f"_hi{i}"] = signal.minimum, signal.maximum
        namespace[f"_p{i}"] = f"{message.name}.{f.name} is "
        enc += [f"    {v} = values[{f.name!r}]",
                f"    if not _isfinite({v}): raise _NonFinite(f'{{_p{i}}}{{{v}}}')"]
        clip = []
        if signal.minimum is not None:
            clip.append(f"if {v} < _lo{i}: {v} = _lo{i}; saturations[{f.name!r}] += 1")
        if signal.maximum is not None:
            clip.append(("elif " if clip else "if ") +
                        f"{v} > _hi{i}: {v} = _hi{i}; saturations[{f.name!r}] += 1")
        enc += ["    " + line for line in clip]
    clipped = "{" + ", ".join(f"{f.name!r}: v{f.index}" for f in payload_fields) + "}"
    little_terms: list[str] = []
    big_terms: list[str] = []
    for f in payload_fields:  # 2) quantise, check the field range, place the bits
        i, r = f.index, f"r{f.index}"
        enc += ["    " + line for line in _quantise_lines(f, f"v{i}", r, f"_c{i}")]
        if f.kind == "f":
            pack = "_pack_f" if f.length == 32 else "_pack_d"
            if f.length == 32:  # struct refuses what bitstruct.c would pack as inf: ask cantools
                enc += [f"    try: {r} = _from_bytes({pack}({r}), 'little')",
                        f"    except OverflowError: return _overflow({clipped}, counter)"]
            else:
                enc += [f"    {r} = _from_bytes({pack}({r}), 'little')"]
            term = f"{r} << {f.shift}"
        else:
            low, high = _raw_range(f)
            enc += [f"    if not {low} <= {r} <= {high}: return _overflow({clipped}, counter)"]
            term = f"({r} & {f.mask:#x}) << {f.shift}" if f.kind == "s" else f"{r} << {f.shift}"
        (big_terms if f.big_endian else little_terms).append(term)
    enc.append(f"    x = {' | '.join(little_terms) or '0'}")
    if big_terms:
        big = " | ".join(big_terms)
        enc.append(f"    x |= _from_bytes(({big}).to_bytes({length}, 'big'), 'little')")
    enc.append(f"    return _seal({profile}, x, {length}, counter, data_id, {data_id_mode}, _tables)"
               f".to_bytes({length}, 'little')")

    dec = ["def decode(data):", "    x = _from_bytes(data, 'little')"]
    if any_big:
        dec.append("    b = _from_bytes(data, 'big')")
    items = []
    for f in fields:
        i = f.index
        word = "b" if f.big_endian else "x"
        raw = f"({word} >> {f.shift} & {f.mask:#x})" if f.shift else f"({word} & {f.mask:#x})"
        if f.kind == "s":
            sign = 1 << (f.length - 1)
            raw = f"(({raw} ^ {sign:#x}) - {sign:#x})"
        elif f.kind == "f":
            unpack = "_unpack_f" if f.length == 32 else "_unpack_d"
            raw = f"{unpack}({raw}.to_bytes({f.length // 8}, 'little'))[0]"
        items.append(f"        {f.name!r}: {_scaled_expression(f, raw, f'_c{i}')},")
    dec += ["    return {", *items, "    }"]

    source = "\n".join(enc) + "\n\n\n" + "\n".join(dec) + "\n"
    exec(compile(source, f"<hydrahil packing {message.name}>", "exec"), namespace)
    return CompiledMessage(namespace["encode"], namespace["decode"], source)
