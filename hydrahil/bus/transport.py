"""Opening python-can buses from arguments or python-can's config files."""
from __future__ import annotations

from typing import Any

import can

from hydrahil.errors import BusError


def _one_line(exc: BaseException) -> str:
    while exc.__cause__ is not None and not str(exc).strip():
        exc = exc.__cause__
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def open_bus(interface: str | None = None, channel: str | int | None = None, bitrate: int | None = None,
             **kwargs: Any) -> can.BusABC:
    """``can.Bus`` with unset values left to python-can's configuration; errors as :class:`BusError`."""
    config: dict[str, Any] = {k: v for k, v in dict(interface=interface, channel=channel, bitrate=bitrate).items()
              if v is not None}
    if interface is not None and interface not in can.VALID_INTERFACES:
        raise BusError(f"unknown interface {interface!r}; python-can knows: "
                       + ", ".join(sorted(can.VALID_INTERFACES)))
    try:
        return can.Bus(**config, **kwargs)
    except Exception as exc:
        raise BusError(f"cannot open bus {config or '(from python-can config)'}: {_one_line(exc)}") from None
