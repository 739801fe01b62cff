"""On-disk cache of sampled-data designs, so every node process does not redesign.

A design is keyed by everything it reads: the plant parameters (and their type), the
cycle, the design options and the source of every hydrahil module the design code
imports, directly or through other modules (found by walking the import statements
from :mod:`hydrahil.tuning.sampled_design`, so editing the valve model's linearisation
or its uncertainty box computes the design afresh). The cache lives under
``$XDG_CACHE_HOME/hydrahil`` (default ``~/.cache/hydrahil``); ``HYDRAHIL_NO_CACHE=1``
turns it off. An unreadable or unwritable cache is ignored.
"""
from __future__ import annotations

import ast
import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

from hydrahil.plants.valve_cylinder import ValveCylinderParams
from hydrahil.tuning.sampled_design import SampledPIGains, design_robust_pi

#: Directory of the ``hydrahil`` package whose sources are hashed.
PACKAGE_ROOT = Path(__file__).resolve().parents[1]
#: The module holding the design; the walk over imports starts here.
DESIGN_MODULE = "hydrahil.tuning.sampled_design"


def _directory() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "hydrahil" / "robust-pi"


def _module_file(name: str) -> Path | None:
    """Source file of the hydrahil module ``name`` under :data:`PACKAGE_ROOT`, None if not one."""
    parts = name.split(".")[1:]
    path = PACKAGE_ROOT.joinpath(*parts)
    candidates = [path / "__init__.py"] + ([path.with_suffix(".py")] if parts else [])
    return next((c for c in candidates if c.is_file()), None)


def _with_packages(names: set[str]) -> set[str]:
    """``names`` and every package above them (importing ``a.b.c`` runs ``a`` and ``a.b``)."""
    return names | {".".join(n.split(".")[:i]) for n in names for i in range(1, n.count(".") + 1)}


def _imported_names(name: str, path: Path, source: bytes) -> set[str]:
    """Every hydrahil name module ``name`` imports anywhere in ``source``, and its packages."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(source, str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return {n for n in _with_packages(names) if n.split(".")[0] == "hydrahil"}


def design_sources() -> dict[str, str]:
    """SHA-256 of the source of every hydrahil module the design imports, by module name."""
    digests: dict[str, str] = {}
    pending = list(_with_packages({DESIGN_MODULE}))
    while pending:
        name = pending.pop()
        path = _module_file(name) if name not in digests else None
        if path is None:
            continue
        source = path.read_bytes()
        digests[name] = hashlib.sha256(source).hexdigest()
        pending.extend(_imported_names(name, path, source) - digests.keys())
    return digests


def design_key(params: ValveCylinderParams, cycle_s: float, options: dict | None = None) -> str:
    """Cache key of the design for ``params``, ``cycle_s`` [s] and the design ``options``."""
    inputs = {"params": [type(params).__qualname__, dataclasses.asdict(params)], "cycle_s": cycle_s,
              "options": options or {}, "sources": design_sources()}
    text = json.dumps(inputs, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def cached_gains(params: ValveCylinderParams, cycle_s: float, **options: Any) -> SampledPIGains:
    """Gains of :func:`design_robust_pi` for ``params``, ``cycle_s`` [s] and ``options``, from disk when known."""
    if os.environ.get("HYDRAHIL_NO_CACHE") == "1":
        return design_robust_pi(cycle_s, params, **options).gains
    path = _directory() / f"{design_key(params, cycle_s, options)}.json"
    try:
        return SampledPIGains(**json.loads(path.read_text()))
    except (OSError, ValueError, TypeError):
        pass
    gains = design_robust_pi(cycle_s, params, **options).gains
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(f".{os.getpid()}.tmp")
        temporary.write_text(json.dumps({k: float(v) for k, v in dataclasses.asdict(gains).items()}))
        temporary.replace(path)
    except OSError:
        pass
    return gains
