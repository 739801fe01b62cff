"""Pack and unpack of the compiled loop over field tables (:meth:`hydrahil.matrix.codec.MessageCodec.encode`
and ``decode``), and the slots of the two nodes' value vectors.

Twin of the encoder and decoder :mod:`hydrahil.matrix.compiled_codec` generates per message: run
per frame from Python, as the node engine would call a shared kernel, :func:`encode`
costs 8.6 us per command frame against the generated encoder's 0.8 us and
:func:`decode` 2.4 against 0.3 us, so this arithmetic is written twice (little-endian
integer fields only here); ``tests/sim/test_compiled_lockstep.py`` keeps the two equal to the bit.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from hydrahil.jit import jitable
from hydrahil.matrix.e2e_profiles import e2e_seal

if TYPE_CHECKING:
    from hydrahil.matrix.codec import MessageCodec

#: Signals of the plant's value vector, in slot order: sensors, then its status frame.
PLANT_SIGNALS = ("PistonPosition", "PistonVelocity", "PressureA", "PressureB", "SpoolPosition",
                 "PlantState", "FaultCommandTimeout", "FaultNonFinite", "FaultOverrun", "FaultEndStop",
                 "RejectedCrc", "RejectedCounter", "RejectedLength", "Overruns", "LoadPressure", "MotorSpeed",
                 "MotorCurrent")
#: Signals of the controller's value vector: its command, then its status frame, then the
#: EHA's and the pump cylinder's commands.
CONTROLLER_SIGNALS = ("ValveCommand", "ControllerState", "StaleSensors", "RejectedCrc", "RejectedCounter",
                      "RejectedLength", "Overruns", "ValveVoltage", "MotorSpeedCommand")
# slots of the plant's value vector (PLANT_SIGNALS) and of the controller's (CONTROLLER_SIGNALS)
X, V, PA, PB, SPOOL = 0, 1, 2, 3, 4
PLANT_STATE, F_TIMEOUT, F_NONFINITE, F_OVERRUN, F_ENDSTOP, P_REJ_CRC, P_REJ_COUNTER, P_REJ_LENGTH, \
    P_OVERRUNS, PL, MOTOR_SPEED, MOTOR_CURRENT = 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16
COMMAND, CONTROLLER_STATE, STALE_SENSORS, C_REJ_CRC, C_REJ_COUNTER, C_REJ_LENGTH, C_OVERRUNS, VOLTAGE, \
    SPEED_COMMAND = range(9)
# conversion kinds of a field
IDENTITY, LINEAR = 0, 1


class CodecTables(NamedTuple):
    """The matrix as the compiled codec reads it: fields of every message, in the loop's message order."""

    fields: np.ndarray        # (f, 5) ints: slot, shift, bits, signed, kind (IDENTITY or LINEAR)
    field_scale: np.ndarray   # (f,) scale of each field's conversion
    field_offset: np.ndarray  # (f,) its offset
    field_low: np.ndarray     # (f,) its DBC minimum (nan: none)
    field_high: np.ndarray    # (f,) its DBC maximum (nan: none)
    msg_fields: np.ndarray    # (n, 2) first and past-last field row of each message
    msg_length: np.ndarray    # (n,) data bytes
    msg_data_id: np.ndarray   # (n,) E2E data ID
    msg_profile: np.ndarray   # (n,) E2E profile (1, 2 or 5)
    msg_data_id_mode: np.ndarray  # (n,) profile 1's data ID mode
    crc_tables: np.ndarray    # (4, 256) the CRC tables (:data:`hydrahil.matrix.crc.CRC_TABLES`)


@jitable(inline=True)
def encode(m: int, values: np.ndarray, counter: int, codec: CodecTables) -> tuple[int, bool]:
    """``(payload, ok)`` of message ``m`` from the sender's ``values`` (:meth:`MessageCodec.encode`)
    with alive ``counter``; not ok for a value the compiled path does not encode (non-finite,
    raw overflow)."""
    fields, field_scale, field_offset = codec.fields, codec.field_scale, codec.field_offset
    field_low, field_high, msg_fields = codec.field_low, codec.field_high, codec.msg_fields
    x = 0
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
        if kind == IDENTITY:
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
    return e2e_seal(codec.msg_profile[m], x, codec.msg_length[m], counter, codec.msg_data_id[m],
                    codec.msg_data_id_mode[m], codec.crc_tables), True


@jitable(inline=True)
def decode(m: int, payload: int, out: np.ndarray, codec: CodecTables) -> None:
    """Physical values of message ``m``'s fields into ``out`` by slot (:meth:`MessageCodec.decode`)."""
    fields, field_scale, field_offset, msg_fields = codec.fields, codec.field_scale, codec.field_offset, \
        codec.msg_fields
    for f in range(msg_fields[m, 0], msg_fields[m, 1]):
        slot, shift, bits, signed, kind = fields[f, 0], fields[f, 1], fields[f, 2], fields[f, 3], fields[f, 4]
        raw = (payload >> shift) & ((1 << bits) - 1)
        if signed:
            sign = 1 << (bits - 1)
            raw = (raw ^ sign) - sign
        if kind == IDENTITY:
            out[slot] = raw
        elif field_offset[f] == 0.0 and field_scale[f] > 0.0:
            out[slot] = raw * field_scale[f]
        else:
            out[slot] = raw * field_scale[f] + field_offset[f]


def field_rows(codec: MessageCodec, slots: tuple[str, ...]) -> list[tuple] | str:
    """Rows ``(slot, shift, bits, signed, kind, scale, offset, low, high)`` of a message's fields
    (E2E fields left out), or why the compiled loop cannot encode it."""
    from cantools.database.conversion import IdentityConversion, LinearConversion, NamedSignalConversion

    from hydrahil.matrix.codec import MessageCodec

    if type(codec) is not MessageCodec or codec.fallback_reason is not None or codec.is_fd or codec.length > 8 \
            or codec.profile == 4:
        return f"message {codec.name} is not a classic E2E-protected message on the precompiled path"
    rows = []
    for signal in codec.message.signals:
        if signal.name in codec.e2e_names:
            continue
        conversion: Any = signal.conversion
        if type(conversion) is NamedSignalConversion:
            conversion = getattr(conversion, "_conversion", None)
        if type(conversion) is IdentityConversion and not conversion.is_float:
            kind = IDENTITY
        elif type(conversion) is LinearConversion and not conversion.is_float:
            kind = LINEAR
        else:
            return f"signal {signal.name}: conversion {type(conversion).__name__}"
        if signal.byte_order != "little_endian" or signal.length > 32 or signal.name not in slots:
            return f"signal {signal.name} is not a little-endian field the compiled loop has a slot for"
        low = math.nan if signal.minimum is None else float(signal.minimum)
        high = math.nan if signal.maximum is None else float(signal.maximum)
        rows.append((slots.index(signal.name), signal.start, signal.length, int(signal.is_signed), kind,
                     float(conversion.scale), float(conversion.offset), low, high))
    return rows


def codec_tables(messages: Sequence[tuple[MessageCodec, tuple[str, ...]]],
                 crc_tables: Sequence[Sequence[int]]) -> CodecTables | str:
    """The :class:`CodecTables` of ``messages`` (pairs of a :class:`~hydrahil.matrix.codec.MessageCodec`
    and the slot names of its sender's value vector) with the CRC tables ``crc_tables``, or why not."""
    rows: list[tuple] = []
    bounds = []
    for codec, slots in messages:
        these = field_rows(codec, slots)
        if isinstance(these, str):
            return these
        bounds.append((len(rows), len(rows) + len(these)))
        rows += these
    table = np.array(rows, dtype=float).reshape(-1, 9)
    return CodecTables(table[:, :5].astype(np.int64), table[:, 5].copy(), table[:, 6].copy(), table[:, 7].copy(),
                       table[:, 8].copy(), np.array(bounds, dtype=np.int64),
                       np.array([c.length for c, _ in messages], dtype=np.int64),
                       np.array([c.data_id for c, _ in messages], dtype=np.int64),
                       np.array([c.profile for c, _ in messages], dtype=np.int64),
                       np.array([c.data_id_mode for c, _ in messages], dtype=np.int64),
                       np.array(crc_tables, dtype=np.int64))
