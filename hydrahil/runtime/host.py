"""Host tuning of a real-time node: frozen garbage collector, SCHED_FIFO, CPU pinning, timer slack.

Each tuning is applied only when asked and only as far as the host permits; what was
refused is reported, never raised, so a node runs the same everywhere and says how.
Scheduler, affinity and timer slack apply to the calling thread and to threads it starts
afterwards. Linux lets a timed wait of a normal thread end up to its timer slack (50 us by
default) late; SCHED_FIFO threads have none.
On a host with few shared cores a SCHED_FIFO thread that spins keeps other work off its
core for the length of the spin: keep the priority modest and the spin short.
"""
from __future__ import annotations

import ctypes
import gc
import os

NOT_REQUESTED = "not requested"
APPLIED = "applied"

_POLICY_NAMES = {getattr(os, name): name for name in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH",
                                                      "SCHED_IDLE") if hasattr(os, name)}


def _scheduler() -> tuple[str, int]:
    """Policy name and priority of the calling thread."""
    if not hasattr(os, "sched_getscheduler"):
        return "unknown", 0
    policy = os.sched_getscheduler(0)
    return _POLICY_NAMES.get(policy, str(policy)), os.sched_getparam(0).sched_priority


def real_time_policy() -> bool:
    """Whether the calling thread runs under SCHED_FIFO or SCHED_RR."""
    return _scheduler()[0] in ("SCHED_FIFO", "SCHED_RR")


_PR_SET_TIMERSLACK, _PR_GET_TIMERSLACK = 29, 30


def _prctl(option: int, value: int = 0) -> int:
    libc = ctypes.CDLL(None, use_errno=True)
    result = libc.prctl(option, ctypes.c_ulong(value), ctypes.c_ulong(0), ctypes.c_ulong(0), ctypes.c_ulong(0))
    if result == -1:
        errno = ctypes.get_errno()
        raise OSError(errno, os.strerror(errno))
    return result


def _timer_slack_ns() -> int | None:
    """Timer slack of the calling thread [ns] (None where unknown)."""
    try:
        return _prctl(_PR_GET_TIMERSLACK)
    except (AttributeError, OSError):
        return None


def _cpus() -> list[int] | None:
    return sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None


def _refused(exc: BaseException) -> str:
    return f"refused: {exc.strerror or exc}" if isinstance(exc, OSError) else f"refused: {exc}"


def prepare_realtime(gc_freeze: bool = True, fifo_priority: int | None = None,
                     cpu: int | list[int] | None = None, timer_slack_ns: int | None = None) -> dict:
    """Tune this process for a periodic loop; return the tunings in effect.

    Parameters
    ----------
    gc_freeze : bool
        Collect once, move every live object to the permanent generation and disable
        the cyclic collector, so that no collection pause falls inside the loop.
    fifo_priority : int, optional
        Run the calling thread under ``SCHED_FIFO`` at this priority (1..99).
    cpu : int or list of int, optional
        Pin the calling thread to these CPUs.
    timer_slack_ns : int, optional
        Timer slack of the calling thread [ns] (>= 1; Linux ``PR_SET_TIMERSLACK``).

    Returns
    -------
    dict
        ``gc`` ("frozen" or "enabled"), ``gc_frozen_objects``, ``scheduler``,
        ``priority``, ``fifo``, ``affinity`` and ``slack`` ("applied", "not
        requested" or "refused: reason"), ``cpus`` and ``timer_slack_ns`` in effect,
        and ``previous`` (what :func:`release_realtime` restores).
    """
    policy, priority = _scheduler()
    previous = {"gc_enabled": gc.isenabled(), "scheduler": policy, "priority": priority, "cpus": _cpus(),
                "timer_slack_ns": _timer_slack_ns()}
    if gc_freeze:
        gc.collect()
        gc.freeze()
        gc.disable()
    fifo = NOT_REQUESTED
    if fifo_priority is not None:
        try:
            low, high = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
            if not low <= fifo_priority <= high:
                raise ValueError(f"priority {fifo_priority} outside {low}..{high}")
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo_priority))
            fifo = APPLIED
        except (AttributeError, OSError, ValueError) as exc:
            fifo = _refused(exc)
    affinity = NOT_REQUESTED
    if cpu is not None:
        cpus = {cpu} if isinstance(cpu, int) else set(cpu)
        try:
            os.sched_setaffinity(0, cpus)
            affinity = APPLIED
        except (AttributeError, OSError, ValueError) as exc:
            affinity = _refused(exc)
    slack = NOT_REQUESTED
    if timer_slack_ns is not None:
        try:
            if timer_slack_ns < 1:
                raise ValueError(f"timer slack must be >= 1 ns, got {timer_slack_ns}")
            _prctl(_PR_SET_TIMERSLACK, timer_slack_ns)
            slack = APPLIED
        except (AttributeError, OSError, ValueError) as exc:
            slack = _refused(exc)
    policy, priority = _scheduler()
    return {"gc": "frozen" if gc_freeze else ("enabled" if gc.isenabled() else "disabled"),
            "gc_frozen_objects": gc.get_freeze_count(), "scheduler": policy, "priority": priority,
            "fifo": fifo, "affinity": affinity, "cpus": _cpus(), "slack": slack,
            "timer_slack_ns": _timer_slack_ns(), "previous": previous}


def release_realtime(tuning: dict) -> None:
    """Undo :func:`prepare_realtime`: collector, scheduler and affinity as they were before."""
    previous = tuning["previous"]
    if tuning["gc"] == "frozen":
        gc.unfreeze()
        if previous["gc_enabled"]:
            gc.enable()
    if tuning["fifo"] == APPLIED:
        policy = getattr(os, previous["scheduler"], os.SCHED_OTHER)
        os.sched_setscheduler(0, policy, os.sched_param(previous["priority"]))
    if tuning["affinity"] == APPLIED and previous["cpus"] is not None:
        os.sched_setaffinity(0, previous["cpus"])
    if tuning.get("slack") == APPLIED and previous["timer_slack_ns"] is not None:
        _prctl(_PR_SET_TIMERSLACK, previous["timer_slack_ns"])
