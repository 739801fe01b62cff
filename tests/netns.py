"""Private network namespaces for cross-process tests on python-can ``udp_multicast``.

Every namespace made here holds nothing but its own loopback, with multicast on and a
route for 224.0.0.0/4 through it, so no frame of a test can leave the machine:

    ip netns add NAME && ip netns exec NAME ip link set lo up
    ip netns exec NAME ip link set lo multicast on
    ip netns exec NAME ip route add 224.0.0.0/4 dev lo

Use :func:`skip_reason` to decide whether such tests can run here (root, ``ip netns``,
``msgpack``), :func:`network_namespace` to make one for the duration of a ``with``
block, and :func:`run_in` / :func:`popen_in` to run commands inside it.

Where these tests must run (as root, or with ``CI=true``: see :func:`required`) a
namespace that cannot be made fails the tests instead of skipping them, so a CI runner
that lost ``ip netns add`` cannot stay green without them.
"""
from __future__ import annotations

import functools
import itertools
import json
import os
import shutil
import subprocess
from contextlib import contextmanager
from pathlib import Path

#: IPv4 multicast group that python-can's ``udp_multicast`` uses by default.
CHANNEL = "239.74.163.2"
#: The checkout the node processes import hydrahil from.
REPO = Path(__file__).resolve().parent.parent


def node_env() -> dict:
    """Environment of a node process: this checkout first on PYTHONPATH, no python-can config."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    for name in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        env.pop(name, None)
    return env


def last_json(proc, timeout: float = 60.0) -> dict:
    """The last non-empty stdout line of a finished node process, as JSON (its summary)."""
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-3000:]
    return json.loads([line for line in out.splitlines() if line.strip()][-1])

_serial = itertools.count()


def _ip(*args: str, timeout: float = 10.0) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=timeout)


def _first_line(text: str) -> str:
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return lines[0] if lines else "(no message)"


def _setup(name: str) -> None:
    """Create ``name`` with a multicast-capable loopback only; raise OSError on failure."""
    steps = [("netns", "add", name),
             ("netns", "exec", name, "ip", "link", "set", "lo", "up"),
             ("netns", "exec", name, "ip", "link", "set", "lo", "multicast", "on"),
             ("netns", "exec", name, "ip", "route", "add", "224.0.0.0/4", "dev", "lo")]
    for i, step in enumerate(steps):
        result = _ip(*step)
        if result.returncode != 0:
            if i > 0:
                _ip("netns", "del", name)
            raise OSError(f"'ip {' '.join(step)}' failed: {_first_line(result.stderr)}")


def _delete(name: str) -> None:
    _ip("netns", "del", name)


def unique_name(prefix: str = "hil") -> str:
    """A namespace name unique to this process and call, e.g. ``hil-4711-0``."""
    return f"{prefix}-{os.getpid()}-{next(_serial)}"


@functools.lru_cache(maxsize=1)
def skip_reason() -> str | None:
    """Why namespace tests cannot run here, or None when they can.

    Checks root, the ``ip`` tool, ``msgpack`` (needed by python-can's udp_multicast)
    and finally makes and deletes a probe namespace, since root alone does not
    guarantee ``ip netns add`` works (containers without CAP_SYS_ADMIN).
    """
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return "needs root to create a network namespace (ip netns add)"
    if shutil.which("ip") is None:
        return "needs the 'ip' tool of iproute2 to create a network namespace (ip netns add)"
    try:
        import msgpack  # noqa: F401
    except ImportError:
        return "needs msgpack for python-can's udp_multicast interface (pip install msgpack)"
    name = unique_name("hil-probe")
    try:
        _setup(name)
    except (OSError, subprocess.SubprocessError) as exc:
        return f"cannot create a network namespace with multicast on lo: {exc}"
    _delete(name)
    return None


def required() -> bool:
    """Whether namespace tests must run here: as root, or with ``CI`` set to true (or 1)."""
    is_root = hasattr(os, "geteuid") and os.geteuid() == 0
    return is_root or os.environ.get("CI", "").strip().lower() in ("true", "1")


def require_or_skip() -> None:
    """Return when a namespace can be made; else skip the test, or fail it where :func:`required`."""
    import pytest

    reason = skip_reason()
    if reason is None:
        return
    if required():
        pytest.fail(f"{reason} (namespace tests are required as root or with CI=true)", pytrace=False)
    pytest.skip(reason)


@contextmanager
def network_namespace(prefix: str = "hil"):
    """Make a fresh namespace (only ``lo``, multicast routed to it), yield its name, delete it."""
    name = unique_name(prefix)
    _setup(name)
    try:
        yield name
    finally:
        _delete(name)


def command_in(name: str, argv: list[str]) -> list[str]:
    """``argv`` prefixed so that it runs inside namespace ``name``.

    ``ip netns exec`` execs the command in place, so the pid of a process started with
    this argv is the command's own pid: signals reach it directly.
    """
    return ["ip", "netns", "exec", name, *map(str, argv)]


def run_in(name: str, argv: list[str], timeout: float = 60.0, **kwargs) -> subprocess.CompletedProcess:
    """Run ``argv`` inside namespace ``name`` to completion (text output captured)."""
    kwargs.setdefault("capture_output", True)
    kwargs.setdefault("text", True)
    return subprocess.run(command_in(name, argv), timeout=timeout, **kwargs)


def popen_in(name: str, argv: list[str], **kwargs) -> subprocess.Popen:
    """Start ``argv`` inside namespace ``name`` (stdout and stderr piped, text mode)."""
    kwargs.setdefault("stdout", subprocess.PIPE)
    kwargs.setdefault("stderr", subprocess.PIPE)
    kwargs.setdefault("text", True)
    return subprocess.Popen(command_in(name, argv), **kwargs)


_WAITER = """
import sys, time, can
frame_id, timeout = int(sys.argv[1]), float(sys.argv[2])
bus = can.Bus(interface="udp_multicast", channel=sys.argv[3])
end = time.monotonic() + timeout
try:
    while time.monotonic() < end:
        msg = bus.recv(timeout=max(0.0, min(0.1, end - time.monotonic())))
        if msg is not None and msg.arbitration_id == frame_id:
            sys.exit(0)
    sys.exit(1)
finally:
    bus.shutdown()
"""


def wait_for_frame(name: str, frame_id: int, timeout: float = 20.0, channel: str = CHANNEL,
                   python: str | None = None) -> bool:
    """Whether a frame with ``frame_id`` is heard on ``channel`` in ``name`` within ``timeout`` s.

    Lets a test start one node only once the other is really on the bus (start-up
    times of seconds are common: imports, law design).
    """
    import sys

    argv = [python or sys.executable, "-c", _WAITER, str(frame_id), str(timeout), channel]
    try:
        return run_in(name, argv, timeout=timeout + 10.0).returncode == 0
    except subprocess.TimeoutExpired:
        return False


def netns_fixture(scope: str = "session", prefix: str = "hil"):
    """A pytest fixture yielding the name of a fresh namespace (see :func:`require_or_skip`).

    In a conftest: ``netns = netns_fixture()``.
    """
    import pytest

    @pytest.fixture(scope=scope)
    def _netns():
        require_or_skip()
        with network_namespace(prefix) as name:
            yield name

    return _netns
