"""Options of a fault kind: name, type, unit, default and range, checked one by one."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from hydrahil.errors import ConfigError

#: Marks an option that has to be given.
REQUIRED = object()


@dataclass(frozen=True)
class Option:
    """One option of a fault kind.

    ``low``/``high`` bound numbers (inclusive; ``low`` exclusive when ``above``),
    ``choices`` bound strings; ``default`` None means "not given".
    """

    name: str
    type: type
    default: object = REQUIRED
    doc: str = ""
    low: float | None = None
    high: float | None = None
    above: bool = False
    choices: tuple[str, ...] = ()

    def interval(self) -> str:
        """The allowed range in interval notation, e.g. ``(0, 1]``."""
        low = "-inf" if self.low is None else f"{self.low:g}"
        high = "inf" if self.high is None else f"{self.high:g}"
        return f"{'(' if self.above or self.low is None else '['}{low}, {high}{']' if self.high is not None else ')'}"

    def check(self, value: Any, where: str) -> Any:
        """``value`` converted to the option's type, or a :class:`ConfigError`."""
        if isinstance(value, str) and self.type is not str:
            value = parse_number(value, self.type, f"{where}: {self.name}")
        if self.type is str:
            if not isinstance(value, str):
                raise ConfigError(f"{where}: {self.name} must be a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ConfigError(f"{where}: {self.name} must be one of {', '.join(self.choices)}, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: {self.name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {self.name} must be finite, got {value}")
        if self.type is int and value != int(value):
            raise ConfigError(f"{where}: {self.name} must be an integer, got {value!r}")
        value = self.type(value)
        too_low = self.low is not None and (value <= self.low if self.above else value < self.low)
        if too_low or (self.high is not None and value > self.high):
            raise ConfigError(f"{where}: {self.name} must be in {self.interval()} ({self.doc}), got {value:g}")
        return value


def parse_number(text: str, kind: type, where: str) -> int | float:
    """``text`` as an int (any base prefix) or a float, or a :class:`ConfigError` naming ``where``."""
    try:
        return int(text, 0) if kind is int else float(text)
    except ValueError:
        raise ConfigError(f"{where}: not {'an integer' if kind is int else 'a number'}: {text!r}") from None
