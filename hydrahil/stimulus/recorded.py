"""Recorded signals for a stimulus: a CSV column, or a signal decoded from a recording.

Times are shifted so the recording's first row (CSV) or first frame (recording) is
at 0 s; ``offset_s`` of the stimulus entry moves them on the run's time axis.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

from hydrahil.errors import ConfigError, DbcError

#: Largest CSV file read [bytes].
CSV_SIZE_LIMIT = 64 * 1024 * 1024


def csv_signal(path: Path, time_column: str, column: str, where: str) -> tuple[list[float], list[float]]:
    """Times [s] and values of ``column`` against ``time_column`` of the CSV file at ``path``."""
    if not path.is_file():
        raise ConfigError(f"{where}: CSV file not found: {path}")
    if path.stat().st_size > CSV_SIZE_LIMIT:
        raise ConfigError(f"{where}: {path.name} is larger than {CSV_SIZE_LIMIT // 2**20} MiB")
    try:
        with path.open(newline="", encoding="utf-8") as stream:
            rows = csv.DictReader(stream)
            names = rows.fieldnames or []
            for name in (time_column, column):
                if name not in names:
                    raise ConfigError(f"{where}: {path.name} has no column {name!r}; it has {', '.join(names) or 'none'}")
            times, values = [], []
            for row in rows:
                line = rows.line_num
                try:
                    times.append(float(row[time_column]))
                    values.append(float(row[column]))
                except (TypeError, ValueError):
                    raise ConfigError(f"{where}: {path.name} line {line}: not a number in "
                                      f"{time_column!r} or {column!r}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{where}: {path.name} is not UTF-8 text") from None
    except csv.Error as exc:
        raise ConfigError(f"{where}: {path.name}: {exc}") from None
    return _from_zero(times), values


def recording_signal(path: Path, dbc: Path, signal: str, where: str) -> tuple[list[float], list[float]]:
    """Times [s] and values [DBC units] of ``signal`` (``Message.Signal``) in the recording at
    ``path`` (python-can's formats) decoded with the DBC at ``dbc``."""
    from hydrahil.matrix.codec import load_database
    from hydrahil.metrics.log_files import LogFile

    message_name, dot, signal_name = signal.partition(".")
    if not dot or not message_name or not signal_name:
        raise ConfigError(f"{where}: signal must be MESSAGE.SIGNAL, got {signal!r}")
    try:
        database = load_database(dbc)
    except DbcError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    try:
        message = database.get_message_by_name(message_name)
    except KeyError:
        raise ConfigError(f"{where}: {dbc.name} has no message {message_name!r}") from None
    if signal_name not in {s.name for s in message.signals}:
        raise ConfigError(f"{where}: message {message_name} has no signal {signal_name!r}")
    log = LogFile(path)
    first: float | None = None
    times: list[float] = []
    values: list[float] = []
    for msg in log:
        first = msg.timestamp if first is None else first
        if msg.arbitration_id != message.frame_id or msg.is_extended_id != message.is_extended_frame:
            continue
        try:
            decoded = message.decode(bytes(msg.data), decode_choices=False)
        except Exception:
            continue
        value = decoded.get(signal_name) if isinstance(decoded, dict) else None
        if isinstance(value, (int, float)) and math.isfinite(value) and (not times or msg.timestamp - first > times[-1]):
            times.append(msg.timestamp - first)
            values.append(float(value))
    if not times:
        raise ConfigError(f"{where}: {path.name} holds no frame of {message_name} with {signal_name}")
    return times, values


def _from_zero(times: list[float]) -> list[float]:
    return [t - times[0] for t in times] if times else times
