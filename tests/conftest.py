"""Shared fixtures: ``netns``, a private network namespace for cross-process bus tests; ``kernel_path``."""
from __future__ import annotations

import netns as _netns
import pytest

import hydrahil.plants.arm2
import hydrahil.plants.eha
import hydrahil.plants.pump_cylinder  # noqa: F401
from hydrahil import jit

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
