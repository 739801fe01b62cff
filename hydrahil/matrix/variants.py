"""Variants of a CAN matrix for what-if studies: other signal resolutions, or none.

A variant keeps every message, ID, cycle time and E2E field of the original and lays
the other signals out again after the E2E header (from byte 2 on, byte 3 for profile 5): ``resolution_factor`` scales each physical
signal's (one with a unit; flags and counts keep their coding)
resolution (2.0 = twice as coarse) with just enough bits for its range; ``None`` makes
each an IEEE double (infinite resolution for every practical purpose), which
needs CAN FD lengths. Variants do not meet the contract on purpose and are never
offered to other tools.
"""
from __future__ import annotations

import copy
import math

from cantools.database.can import Signal
from cantools.database.conversion import LinearConversion

from hydrahil.errors import ConfigError
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.matrix.e2e_profiles import header_bits

FD_LENGTHS = (8, 12, 16, 20, 24, 32, 48, 64)


def _bits_for(signal: Signal, scale: float) -> int:
    """Bits that code ``signal``'s physical range at resolution ``scale`` [physical unit per bit]:
    its DBC range, or without one the range its present field codes."""
    if signal.minimum is None or signal.maximum is None:
        physical_span = ((1 << signal.length) - 1) * abs(signal.scale)
    else:
        physical_span = signal.maximum - signal.minimum
    span = physical_span / scale
    return max(1, math.ceil(math.log2(span + 1))) + (1 if signal.is_signed else 0)


def matrix_variant(codec: MatrixCodec, resolution_factor: float | None) -> MatrixCodec:
    """A copy of ``codec``'s matrix with signal resolutions scaled (or doubles for None)."""
    if resolution_factor is not None and not resolution_factor > 0:
        raise ConfigError(f"resolution factor must be > 0, got {resolution_factor}")
    database = copy.deepcopy(codec.database)
    for message in database.messages:
        mc = codec.by_name[message.name]
        start = (header_bits(mc.profile, mc.data_id_mode) + 7) // 8 * 8
        for signal in message.signals:
            if signal.name in mc.e2e_names:
                continue
            if not signal.unit:  # states, flags and counts keep their coding
                pass
            elif resolution_factor is None:
                signal.conversion = LinearConversion(1.0, 0.0, is_float=True)
                signal.length, signal.is_signed = 64, True
                start = (start + 7) // 8 * 8
            else:
                scale = signal.scale * resolution_factor
                length = _bits_for(signal, scale)  # of the present coding, before it changes
                signal.conversion = LinearConversion(scale, signal.offset, is_float=False)
                signal.length = length
            signal.start = start
            start += signal.length
        length = (start + 7) // 8
        if length > 8:
            message.is_fd = True
            length = next(n for n in FD_LENGTHS if n >= length)
        message.length = max(length, message.length if length <= 8 else 0)
        message.refresh()
    tag = "ideal" if resolution_factor is None else f"x{resolution_factor:g}"
    return MatrixCodec(codec.path.with_name(f"{codec.path.stem}-{tag}.dbc"), database=database)
