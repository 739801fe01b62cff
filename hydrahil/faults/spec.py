"""What a fault is: a kind, a window in time and checked options.

A fault is written ``KIND:START:DURATION[:name=value,...]`` on the command line (times
in seconds from the start of the run, ``inf`` for a duration to the end of the run) or
as one entry of a scenario file. Every kind declares its options with type, unit and
range (:data:`~hydrahil.faults.kinds.KINDS`); anything unknown, missing or out of range
is a one-line :class:`ConfigError`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from hydrahil.errors import ConfigError
from hydrahil.faults.kinds import KINDS
from hydrahil.faults.options import REQUIRED, parse_number

#: Longest fault window start accepted [s] (about 11.6 days).
LATEST_START_S = 1e6


@dataclass(frozen=True)
class FaultSpec:
    """One scheduled fault.

    Attributes
    ----------
    kind : str
    start_s : float
        Start, from the start of the run [s]; the fault acts from the first tick of
        its node at or after it.
    duration_s : float
        Length of the window [s] (``inf``: to the end of the run).
    options : dict
        Every option of the kind, defaults filled in (None: not given).
    """

    kind: str
    start_s: float
    duration_s: float
    options: dict = field(default_factory=dict)

    @property
    def family(self) -> str:
        return KINDS[self.kind].family

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def text(self) -> str:
        """The fault in command-line form."""
        defaults = {o.name: o.default for o in KINDS[self.kind].options}
        given = ",".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                         for k, v in self.options.items() if v is not None and v != defaults[k])
        return f"{self.kind}:{self.start_s:g}:{self.duration_s:g}" + (f":{given}" if given else "")

    def __getitem__(self, name: str) -> Any:
        return self.options[name]


def make_fault(kind: str, start_s: float | str, duration_s: float | str = math.inf, where: str | None = None,
               **options: Any) -> FaultSpec:
    """A checked :class:`FaultSpec`; ``where`` names the source in error messages."""
    where = where or f"fault {kind}"
    if kind not in KINDS:
        raise ConfigError(f"{where}: unknown fault kind {kind!r}; choose from: {', '.join(KINDS)}")
    spec = KINDS[kind]
    start = _seconds(start_s, f"{where}: start")
    duration = _seconds(duration_s, f"{where}: duration")
    if not 0.0 <= start <= LATEST_START_S:
        raise ConfigError(f"{where}: start must be in [0, {LATEST_START_S:g}] s, got {start:g}")
    if not duration > 0:
        raise ConfigError(f"{where}: duration must be > 0 s (inf: to the end), got {duration:g}")
    known = {o.name for o in spec.options}
    unknown = sorted(set(options) - known)
    if unknown:
        choose = f"; {kind} takes: {', '.join(sorted(known))}" if known else f"; {kind} takes none"
        raise ConfigError(f"{where}: unknown option(s) {', '.join(map(repr, unknown))}{choose}")
    values = {}
    for option in spec.options:
        if option.name in options:
            values[option.name] = option.check(options[option.name], where)
        elif option.default is REQUIRED:
            raise ConfigError(f"{where}: option {option.name} is required ({option.doc})")
        else:
            values[option.name] = option.default
    spec.effect.check_options(values, where)
    return FaultSpec(kind, start, duration, values)


def parse_fault(text: str) -> FaultSpec:
    """``KIND:START:DURATION[:name=value,...]`` as a checked :class:`FaultSpec`."""
    where = f"fault {text!r}"
    parts = text.strip().split(":", 3)
    if len(parts) < 3:
        raise ConfigError(f"{where}: expected KIND:START:DURATION[:name=value,...]")
    kind, start, duration = (p.strip() for p in parts[:3])
    options = {}
    for item in (parts[3].split(",") if len(parts) == 4 and parts[3].strip() else []):
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"{where}: option {item!r} is not name=value")
        if name.strip() in options:
            raise ConfigError(f"{where}: option {name.strip()} given twice")
        options[name.strip()] = value.strip()
    return make_fault(kind, start, duration, where=where, **options)


def _seconds(value: object, where: str) -> float:
    if isinstance(value, str):
        value = parse_number(value, float, where)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ConfigError(f"{where} must be a number of seconds, got {value!r}")
    return float(value)
