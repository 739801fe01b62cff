"""Discrete-time control laws: ``reset()``, ``step(signals, reference) -> commands``."""
from __future__ import annotations

from typing import Protocol

from hydrahil.controllers.base import ControlLaw


class LawMaker(Protocol):
    """What makes a drive's laws by name: :class:`hydrahil.drives.Drive` (in a layer above)."""

    def make_law(self, name: str, cycle_s: float, params: dict | None = None,
                 **options: object) -> ControlLaw: ...


def make_law(name: str, drive: LawMaker, cycle_s: float, params: dict | None = None,
             **options: object) -> ControlLaw:
    """The law ``name`` of ``drive`` running every ``cycle_s`` seconds (see :meth:`Drive.make_law`)."""
    return drive.make_law(name, cycle_s, params, **options)
