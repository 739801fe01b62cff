"""Shared fixtures: ``netns``, a private network namespace for cross-process bus tests; ``kernel_path``."""
from __future__ import annotations

import sys
from pathlib import Path

import netns as _netns
import pytest

import hydrahil.plants.arm2
import hydrahil.plants.eha
import hydrahil.plants.pump_cylinder  # noqa: F401
from hydrahil import jit

# Test folders on sys.path: test modules live in folders that mirror the package (tests/bus/, tests/matrix/, ...),
# without __init__.py; pytest imports each by its file name. With tests/ and every test folder on the
# path, helper modules (netns, faults_harness, ...) and test modules that others import from
# (test_cli_errors, test_canopen_foreign_master, ...) are found from every folder, tests/vcan/ too.
_TESTS = Path(__file__).resolve().parent
for _folder in [_TESTS, *sorted(p for p in _TESTS.iterdir() if p.is_dir() and any(p.glob("test_*.py")))]:
    if str(_folder) not in sys.path:
        sys.path.append(str(_folder))

#: Session-scoped: the name of a fresh network namespace holding only ``lo`` (multicast
#: routed to it); tests using it are skipped, with the reason, where none can be made.
netns = _netns.netns_fixture(scope="session")


@pytest.fixture
def kernel_path(monkeypatch):
    """``use(compiled)``: the plant kernels resolve again, compiled (skipped without numba) or as Python."""
    def use(compiled: bool):
        if compiled:
            pytest.importorskip("numba")
        monkeypatch.setenv(jit.ENV, "1" if compiled else "0")
        jit.reset_kernels()
        assert all(kernel.compiled is compiled for kernel in jit.kernels())

    yield use
    monkeypatch.delenv(jit.ENV, raising=False)
    jit.reset_kernels()
