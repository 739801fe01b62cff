"""Checks and overrides shared by the parameter sets of the drives."""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import fields, replace
from functools import cached_property
from typing import Any

from hydrahil.errors import ConfigError


def check_parameters(params: Any, positive: Iterable[str] = (), nonnegative: Iterable[str] = ()) -> None:
    """Refuse non-finite values, and non-positive / negative ones among the names given.

    Raises
    ------
    ConfigError
        Naming the first offending parameter.
    """
    for f in fields(params):
        value = getattr(params, f.name)
        if not math.isfinite(value):
            raise ConfigError(f"parameter {f.name} must be finite, got {value}")
    for name in positive:
        if getattr(params, name) <= 0:
            raise ConfigError(f"parameter {name} must be > 0, got {getattr(params, name)}")
    for name in nonnegative:
        if getattr(params, name) < 0:
            raise ConfigError(f"parameter {name} must be >= 0, got {getattr(params, name)}")


class Overridable:
    """Mixin of frozen parameter dataclasses: ``with_overrides`` refuses unknown names."""

    def with_overrides(self, **overrides):
        """Copy with some parameters replaced; unknown names are refused."""
        names = [f.name for f in fields(self)]
        unknown = set(overrides) - set(names)
        if unknown:
            raise ConfigError(f"unknown plant parameter(s): {', '.join(sorted(unknown))}; "
                              f"{type(self).__name__} has {', '.join(names)}")
        return replace(self, **overrides)

    @cached_property
    def kernel_values(self) -> tuple[float, ...]:
        """Every parameter as a float, in field order: the argument of the compiled kernels."""
        # the mixin is used on dataclasses only
        return tuple(float(getattr(self, f.name)) for f in fields(self))  # type: ignore[arg-type]
