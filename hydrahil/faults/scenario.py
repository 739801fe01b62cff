"""Scenario files: a list of faults in TOML or JSON, checked strictly.

TOML::

    [[fault]]
    kind = "drop"
    start_s = 1.0
    duration_s = 0.05
    sender = "controller"

JSON: ``{"fault": [{"kind": "drop", "start_s": 1.0, "duration_s": 0.05, ...}]}``.
``duration_s`` may be left out (the fault lasts to the end of the run); every other key
of an entry is an option of its kind (:data:`hydrahil.faults.kinds.KINDS`).
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

from hydrahil.errors import ConfigError
from hydrahil.faults.spec import FaultSpec, make_fault

#: Largest scenario file read [bytes].
SCENARIO_SIZE_LIMIT = 1024 * 1024
_PARSERS = {".toml": tomllib.loads, ".json": json.loads}


def load_scenario(path: str | Path) -> list[FaultSpec]:
    """The faults of the scenario file at ``path`` (``.toml`` or ``.json``), in file order."""
    path = Path(path)
    where = path.name
    if not path.is_file():
        raise ConfigError(f"scenario file not found: {path}")
    parse = _PARSERS.get(path.suffix.lower())
    if parse is None:
        raise ConfigError(f"{where}: scenario files are .toml or .json, got {path.suffix or 'no suffix'!r}")
    if path.stat().st_size > SCENARIO_SIZE_LIMIT:
        raise ConfigError(f"{where}: larger than {SCENARIO_SIZE_LIMIT // 1024} KiB")
    try:
        document = parse(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{where}: not UTF-8 text") from None
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, RecursionError) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{where}: {detail}") from None
    return faults_from_document(document, where)


def faults_from_document(document: object, where: str) -> list[FaultSpec]:
    """The faults of an already parsed scenario (``{"fault": [entry, ...]}``)."""
    if not isinstance(document, dict):
        raise ConfigError(f"{where}: expected a table with a 'fault' list at the top")
    unknown = sorted(set(document) - {"fault"})
    if unknown:
        raise ConfigError(f"{where}: unknown top-level key(s) {', '.join(map(repr, unknown))}; expected: fault")
    entries = document.get("fault", [])
    if not isinstance(entries, list):
        raise ConfigError(f"{where}: 'fault' must be a list of tables")
    faults = []
    for number, entry in enumerate(entries, start=1):
        here = f"{where}: fault {number}"
        if not isinstance(entry, dict):
            raise ConfigError(f"{here}: expected a table, got {type(entry).__name__}")
        options = dict(entry)
        missing = [key for key in ("kind", "start_s") if key not in options]
        if missing:
            raise ConfigError(f"{here}: {' and '.join(missing)} required")
        kind = options.pop("kind")
        if not isinstance(kind, str):
            raise ConfigError(f"{here}: kind must be a string, got {kind!r}")
        start = options.pop("start_s")
        duration = options.pop("duration_s", math.inf)
        faults.append(make_fault(kind, start, duration, where=f"{here} ({kind})", **options))
    return faults
