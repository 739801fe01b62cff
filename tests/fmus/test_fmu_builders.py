"""A missing tool chain skips the FMU tests with the reason, and fails them under CI."""
from __future__ import annotations

import pytest
from fmu_builders import require_tools


def test_present_tools_pass():
    require_tools("gcc", modules=("fmpy",))


def test_a_missing_program_skips_with_its_name(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no-such-compiler not found"):
        require_tools("gcc", "no-such-compiler")


def test_a_missing_package_fails_under_ci(monkeypatch):
    monkeypatch.setenv("CI", "true")
    with pytest.raises((pytest.fail.Exception, pytest.skip.Exception), match="no_such_package not found") as stopped:
        require_tools(modules=("fmpy", "no_such_package"))
    assert stopped.type is pytest.fail.Exception
