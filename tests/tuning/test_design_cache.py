"""The on-disk design cache returns exactly the design, survives a broken file and is keyed on what the design reads."""
import dataclasses
import shutil
import subprocess
import sys

import pytest

from hydrahil.plants.valve_cylinder import ValveCylinderParams
from hydrahil.tuning import design_cache
from hydrahil.tuning.sampled_design import design_robust_pi


def test_cache_returns_the_design_and_ignores_a_broken_file(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("HYDRAHIL_NO_CACHE", raising=False)
    params = ValveCylinderParams()
    fresh = design_robust_pi(2e-3, params).gains
    first = design_cache.cached_gains(params, 2e-3)        # computes and stores
    files = list((tmp_path / "hydrahil" / "robust-pi").glob("*.json"))
    assert len(files) == 1
    second = design_cache.cached_gains(params, 2e-3)       # reads back
    assert dataclasses.astuple(first) == dataclasses.astuple(second) == dataclasses.astuple(fresh)
    files[0].write_text("{not json")
    assert dataclasses.astuple(design_cache.cached_gains(params, 2e-3)) == dataclasses.astuple(fresh)
    other = design_cache.cached_gains(params.with_overrides(m=13.0), 2e-3)
    assert other != fresh and len(list(files[0].parent.glob("*.json"))) == 2


IMPORTED_BY_THE_DESIGN = """
import sys
import hydrahil.tuning.sampled_design
print(" ".join(name for name in sys.modules if name.split(".")[0] == "hydrahil"))
"""


def test_key_covers_every_module_the_design_imports():
    done = subprocess.run([sys.executable, "-c", IMPORTED_BY_THE_DESIGN], capture_output=True, text=True,
                          timeout=120, check=True)
    loaded = set(done.stdout.split())
    assert {"hydrahil.plants.valve_cylinder", "hydrahil.plants.integrators"} <= loaded
    assert loaded <= set(design_cache.design_sources())


def _edit(root, module: str, old: str, new: str) -> None:
    path = root.joinpath(*module.split(".")[1:]).with_suffix(".py")
    source = path.read_text()
    assert old in source
    path.write_text(source.replace(old, new, 1))


@pytest.mark.parametrize("module, old, new", [
    ("hydrahil.plants.valve_cylinder", "def linearised_matrices(p", "def linearised_matrices(p  "),
    ("hydrahil.plants.valve_cylinder", "UNCERTAINTY_BOX = {", 'UNCERTAINTY_BOX = {"V0": (1e-4, 2e-4), '),
    ("hydrahil.plants.integrators", "def ", "def  "),                                    # imported by the plant
])
def test_editing_what_the_design_reads_changes_the_key(tmp_path, monkeypatch, module, old, new):
    params = ValveCylinderParams()
    original = design_cache.design_key(params, 1e-3)
    copy = tmp_path / "hydrahil"
    shutil.copytree(design_cache.PACKAGE_ROOT, copy, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(design_cache, "PACKAGE_ROOT", copy)
    assert design_cache.design_key(params, 1e-3) == original
    _edit(copy, "hydrahil.commands.demo", "def ", "def  ")                   # not read by the design
    assert design_cache.design_key(params, 1e-3) == original
    _edit(copy, module, old, new)
    assert design_cache.design_key(params, 1e-3) != original


def test_key_changes_with_cycle_and_options():
    params = ValveCylinderParams()
    keys = {design_cache.design_key(params, 1e-3), design_cache.design_key(params, 2e-3),
            design_cache.design_key(params, 1e-3, {"min_decay": 20.0})}
    assert len(keys) == 3
