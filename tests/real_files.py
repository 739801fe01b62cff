"""Real makers' files (EDS, DCF, J1939 DBCs) from the folder beside the repository.

The files live in ``shared/real-devices`` beside the repository or beside one of its
parent folders (or where ``HYDRAHIL_REAL_DEVICES`` points) and are never copied into the
repository. Where the folder is missing a test skips with
the reason; in CI (``CI`` set) it fails instead, so a CI run never passes without them.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def real_devices_folder() -> Path:
    """The folder of real makers' files: ``eds/``, ``dbc/`` and ``SOURCES.md``.

    Skips the calling test where the folder is missing, fails in CI.
    """
    named = os.environ.get("HYDRAHIL_REAL_DEVICES")
    beside = [parent / "shared" / "real-devices" for parent in REPO.parents]
    folder = Path(named) if named else next((f for f in beside if (f / "SOURCES.md").is_file()), beside[0])
    if not (folder / "SOURCES.md").is_file():
        reason = f"real makers' files not found at {folder} (set HYDRAHIL_REAL_DEVICES)"
        if os.environ.get("CI"):
            pytest.fail(reason)
        pytest.skip(reason)
    return folder


def real_files(kind: str, *suffixes: str) -> list[Path]:
    """The real files of one kind, sorted by name.

    Parameters
    ----------
    kind : str
        ``"eds"`` or ``"dbc"``: the sub-folder.
    suffixes : str
        File name endings to keep, lower case (e.g. ``".eds", ".dcf"``).
    """
    folder = real_devices_folder() / kind
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in suffixes)
