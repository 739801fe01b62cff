"""The namespace helper's policy: skip where namespaces are optional, fail where required."""
import subprocess

import netns
import pytest


@pytest.fixture
def broken_ip(monkeypatch):
    """``ip netns add`` fails as in a container without CAP_SYS_ADMIN; the cached verdict is redone."""
    def ip(*args, timeout=10.0):
        failed = args[:2] == ("netns", "add")
        return subprocess.CompletedProcess(["ip", *args], 1 if failed else 0, "",
                                           "mount --make-shared /run/netns failed: Operation not permitted"
                                           if failed else "")

    monkeypatch.setattr(netns, "_ip", ip)
    monkeypatch.setattr(netns.shutil, "which", lambda name: f"/usr/sbin/{name}")
    netns.skip_reason.cache_clear()
    yield
    netns.skip_reason.cache_clear()


def verdict() -> tuple[str, str]:
    """What :func:`netns.require_or_skip` did: ("fail" | "skip" | "run", message)."""
    try:
        netns.require_or_skip()
    except pytest.fail.Exception as exc:
        return "fail", str(exc)
    except pytest.skip.Exception as exc:
        return "skip", str(exc)
    return "run", ""


def as_user(monkeypatch, uid: int, ci: str | None) -> None:
    monkeypatch.setattr(netns.os, "geteuid", lambda: uid)
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)


@pytest.mark.parametrize("uid, ci", [(0, None), (0, "false"), (1000, "true"), (1000, "1")])
def test_failed_namespace_setup_fails_where_required(monkeypatch, broken_ip, uid, ci):
    pytest.importorskip("msgpack")
    as_user(monkeypatch, uid, ci)
    assert netns.required()
    outcome, message = verdict()
    assert outcome == "fail", (outcome, message)
    assert ("cannot create a network namespace" if uid == 0 else "needs root") in message


def test_non_root_local_run_skips_with_the_reason(monkeypatch, broken_ip):
    as_user(monkeypatch, 1000, None)
    assert not netns.required()
    outcome, message = verdict()
    assert outcome == "skip" and "needs root" in message, (outcome, message)


def test_this_machine_follows_the_policy():
    """Here, unpatched: returns when a namespace can be made, else skips or fails as above."""
    netns.require_or_skip()
