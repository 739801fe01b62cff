"""The EDS files hydrahil ships (``hydrahil/devices/eds/*.eds``) and their object dictionaries."""
from __future__ import annotations

import io
import re
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

import canopen

from hydrahil.devices.slave.lss import UNCONFIGURED
from hydrahil.errors import ConfigError

_NAME = re.compile(r"^[a-z0-9_]+$")


def _eds_dir():
    return resources.files("hydrahil.devices").joinpath("eds")


def shipped_eds() -> list[str]:
    """Names of the shipped EDS files, without the ``.eds`` suffix, sorted."""
    return sorted(entry.name[:-4] for entry in _eds_dir().iterdir() if entry.name.endswith(".eds"))


def _eds_file(name: str) -> Traversable:
    """The shipped EDS ``name`` as an importlib.resources Traversable; ConfigError if unknown."""
    entry = _eds_dir().joinpath(f"{name}.eds") if _NAME.match(name) else None
    if entry is None or not entry.is_file():
        raise ConfigError(f"unknown EDS {name!r}; shipped: {', '.join(shipped_eds()) or 'none'}")
    return entry


def eds_path(name: str) -> Path:
    """Path of the shipped EDS file ``name`` (e.g. ``"cia406_encoder"``), for a master's tools.

    Raises
    ------
    ConfigError
        ``name`` is not one of :func:`shipped_eds`.
    """
    return Path(str(_eds_file(name)))


def load_eds(name: str, node_id: int | None = None) -> canopen.ObjectDictionary:
    """A fresh object dictionary from the shipped EDS ``name`` (read as a package resource,
    so also from a zipped package).

    ``node_id`` resolves the ``$NODEID`` defaults (COB-IDs) and is recorded as the
    dictionary's ``node_id``; 0xFF (a device waiting for its node ID by LSS) is none.
    """
    entry = _eds_file(name)
    if node_id == UNCONFIGURED:
        node_id = None
    if node_id is not None and not 1 <= node_id <= 127:
        raise ConfigError(f"CANopen node ID {node_id} out of range 1..127")
    stream = io.StringIO(entry.read_text(encoding="ascii"))
    stream.name = entry.name   # canopen tells the format by the name's suffix
    try:
        od = canopen.import_od(stream, node_id)
    except Exception as exc:  # configparser and canopen raise many kinds on a broken file
        raise ConfigError(f"{entry.name}: does not import as an EDS: {exc}") from None
    if node_id is not None:
        od.node_id = node_id
    return od
