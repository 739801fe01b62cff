"""The EDS files hydrahil ships (``hydrahil/devices/eds/*.eds``) and their object dictionaries."""
from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import canopen

from hydrahil.errors import ConfigError

_NAME = re.compile(r"^[a-z0-9_]+$")


def _eds_dir():
    return resources.files("hydrahil.devices").joinpath("eds")


def shipped_eds() -> list[str]:
    """Names of the shipped EDS files, without the ``.eds`` suffix, sorted."""
    return sorted(entry.name[:-4] for entry in _eds_dir().iterdir() if entry.name.endswith(".eds"))


def eds_path(name: str) -> Path:
    """Path of the shipped EDS file ``name`` (e.g. ``"cia406_encoder"``).

    Raises
    ------
    ConfigError
        ``name`` is not one of :func:`shipped_eds`.
    """
    path = _eds_dir().joinpath(f"{name}.eds") if _NAME.match(name) else None
    if path is None or not path.is_file():
        raise ConfigError(f"unknown EDS {name!r}; shipped: {', '.join(shipped_eds()) or 'none'}")
    return Path(str(path))


def load_eds(name: str, node_id: int | None = None) -> canopen.ObjectDictionary:
    """A fresh object dictionary from the shipped EDS ``name``.

    ``node_id`` resolves the ``$NODEID`` defaults (COB-IDs) and is recorded as the
    dictionary's ``node_id``.
    """
    path = eds_path(name)
    if node_id is not None and not 1 <= node_id <= 127:
        raise ConfigError(f"CANopen node ID {node_id} out of range 1..127")
    try:
        od = canopen.import_od(str(path), node_id)
    except Exception as exc:  # configparser and canopen raise many kinds on a broken file
        raise ConfigError(f"{path.name}: does not import as an EDS: {exc}") from None
    if node_id is not None:
        od.node_id = node_id
    return od
