"""The package as a user gets it: sdist -> wheel -> fresh venv, every command run from elsewhere.

The sdist is built from a copy of the source tree, the wheel from the unpacked sdist (so
whatever the sdist leaves out the wheel lacks too), both with setuptools' PEP 517 backend
and no network. The venv gets the wheel with ``--no-deps``; the running interpreter's
site-packages, appended by a ``.pth`` file, provides numpy, cantools and the rest.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import tomllib
import zipfile
from pathlib import Path

import pytest

from hydrahil.drives import DRIVES

pytestmark = pytest.mark.wheel

REPO = Path(__file__).resolve().parents[1]
MATRICES = sorted(p.name for p in (REPO / "dbc").glob("*.dbc"))
NOT_SOURCE = shutil.ignore_patterns(".git", ".venv", "build", "dist", "*.egg-info", "__pycache__",
                                    ".pytest_cache", ".hypothesis", ".mypy_cache", ".ruff_cache", "results")


def _run(*argv, cwd, env=None) -> subprocess.CompletedProcess:
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def _build(hook: str, source: Path, out: Path) -> Path:
    """Run the PEP 517 ``hook`` of ``source`` into ``out``; the one file it wrote."""
    out.mkdir()
    done = _run(sys.executable, "-c", f"import sys; from setuptools import build_meta; build_meta.{hook}(sys.argv[1])",
                str(out), cwd=source)
    assert done.returncode == 0, done.stderr
    (built,) = out.iterdir()
    return built


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """``(venv python, environment, a directory outside the repository, sdist names, wheel names)``."""
    tmp = tmp_path_factory.mktemp("wheel")
    source = tmp / "source"
    shutil.copytree(REPO, source, ignore=NOT_SOURCE)
    sdist = _build("build_sdist", source, tmp / "sdist")
    with tarfile.open(sdist) as archive:
        sdist_names = archive.getnames()
        safe = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}     # Python >= 3.11.4
        archive.extractall(tmp / "unpacked", **safe)
    (unpacked,) = (tmp / "unpacked").iterdir()
    wheel = _build("build_wheel", unpacked, tmp / "wheel")
    with zipfile.ZipFile(wheel) as archive:
        wheel_names = archive.namelist()

    # nothing of the checkout may leak into the fresh venv, at install time or at run time
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["XDG_CACHE_HOME"] = str(tmp / "cache")
    venv = tmp / "venv"
    _run(sys.executable, "-m", "venv", "--without-pip", str(venv), cwd=tmp).check_returncode()
    python = venv / "bin" / "python"
    done = _run(sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", "--no-index",
                str(wheel), cwd=tmp, env=env)
    assert done.returncode == 0, done.stderr
    site = _run(str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])", cwd=tmp)
    dependencies = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (Path(site.stdout.strip()) / "dependencies.pth").write_text("\n".join(sorted(dependencies)) + "\n")

    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    return python, env, elsewhere, sdist_names, wheel_names


def test_sdist_and_wheel_carry_the_matrices_and_py_typed(installed):
    *_, sdist_names, wheel_names = installed
    assert MATRICES, "no DBC files in dbc/"
    root = sdist_names[0].split("/")[0]
    assert {f"{root}/dbc/{name}" for name in MATRICES} <= set(sdist_names)
    assert {f"hydrahil/dbc/{name}" for name in MATRICES} | {"hydrahil/py.typed"} <= set(wheel_names)


def test_installed_package_is_the_wheel_and_finds_its_matrices(installed):
    python, env, elsewhere, *_ = installed
    done = _run(str(python), "-c", "import hydrahil, hydrahil.drives as d; print(hydrahil.__file__); print(d.DBC_DIR)",
                cwd=elsewhere, env=env)
    assert done.returncode == 0, done.stderr
    module, matrices = (Path(line) for line in done.stdout.split())
    venv = python.parent.parent
    assert module.is_relative_to(venv) and matrices.is_relative_to(venv)
    assert sorted(p.name for p in matrices.glob("*.dbc")) == MATRICES


@pytest.mark.parametrize("model", sorted(DRIVES))
def test_every_model_runs_from_elsewhere(installed, model):
    python, env, elsewhere, *_ = installed
    done = _run(str(python.parent / "hydrahil"), "demo", "--model", model, "--clock", "virtual",
                "--duration", "0.2", "--plot", "none", "--json", cwd=elsewhere, env=env)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["model"] == model


def test_busload_and_version_from_elsewhere(installed):
    python, env, elsewhere, *_ = installed
    done = _run(str(python.parent / "hydrahil"), "busload", "--json", cwd=elsewhere, env=env)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)
    done = _run(str(python.parent / "hydrahil"), "--version", cwd=elsewhere, env=env)
    assert done.returncode == 0, done.stderr
    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert done.stdout.split() == ["hydrahil", declared]


def test_hil_plant_fixture_comes_with_the_installed_plugin(installed):
    python, env, elsewhere, *_ = installed
    (elsewhere / "test_user_hil.py").write_text(
        "def test_plant_alone_never_runs(hil_plant):\n"
        "    hil_plant.run(0.2).assert_never_running()\n")
    done = _run(str(python), "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_user_hil.py", cwd=elsewhere, env=env)
    assert done.returncode == 0, done.stdout + done.stderr


def test_installed_package_compiles_its_plant_kernel_and_caches_outside_itself(installed):
    python, env, elsewhere, *_ = installed
    probe = ("import importlib.metadata as m, json\n"
             "from hydrahil.plants.valve_cylinder import ADVANCE_HELD, ValveCylinderPlant\n"
             "plant = ValveCylinderPlant()\n"
             "plant.apply_command({'ValveCommand': 20.0})\n"
             "plant.advance(1e-3)\n"
             "print(json.dumps({'compiled': ADVANCE_HELD.compiled,\n"
             "                  'requires': [r for r in m.requires('hydrahil') if r.startswith('numba')]}))\n")
    done = _run(str(python), "-c", probe, cwd=elsewhere, env={**env, "HYDRAHIL_JIT_AFTER": "0"})
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    result = json.loads(done.stdout)
    assert result["compiled"] and result["requires"] and "platform_machine" in result["requires"][0]
    venv = python.parent.parent
    assert not list(venv.rglob("*.nbi"))  # nothing written into the installed package
    assert list((Path(env["XDG_CACHE_HOME"]) / "hydrahil" / "numba").rglob("*.nbi"))
