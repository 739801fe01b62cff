"""The values a rest-bus message starts with and is judged active by, from the DBC.

``GenSigStartValue`` and ``GenSigInactiveValue`` are raw values (as Vector's tools write
and read them): a signal starts at ``raw * factor + offset`` in its DBC unit. A signal
without a start value starts at raw 0.
"""
from __future__ import annotations

from cantools.database.can import Database, Message, Signal

from hydrahil.restbus.timing import attribute


def physical(signal: Signal, raw: float) -> float:
    """The physical value [DBC unit] of ``signal``'s raw value ``raw``."""
    return float(signal.conversion.raw_to_scaled(raw, decode_choices=False))  # type: ignore[arg-type]  # no choices: a number


def start_values(database: Database, message: Message) -> dict[str, float]:
    """Every signal of ``message`` at its ``GenSigStartValue`` [DBC units] (raw 0 without one)."""
    values = {}
    for signal in message.signals:
        raw = signal.raw_initial
        if raw is None:
            raw = attribute(database, signal, "GenSigStartValue")
        values[signal.name] = physical(signal, _number(raw))
    return values


def inactive_values(database: Database, message: Message) -> dict[str, float]:
    """Every signal of ``message`` at its ``GenSigInactiveValue`` [DBC units] (raw 0 without one)."""
    return {s.name: physical(s, _number(attribute(database, s, "GenSigInactiveValue"))) for s in message.signals}


def _number(value: object) -> float:
    try:
        return float(value or 0)  # type: ignore[arg-type]  # checked: a bad value is 0
    except (TypeError, ValueError):
        return 0.0
