"""What the figures were measured on: CPU, cores, kernel, Python, library versions, load, code."""
from __future__ import annotations

import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("python-can", "cantools", "numpy", "msgpack")


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _git(*args: str) -> str | None:
    try:
        result = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return result.stdout.rstrip("\n") if result.returncode == 0 else None


def load_average() -> list[float] | None:
    """1, 5 and 15 minute load averages (runnable tasks)."""
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None


def machine_info() -> dict:
    """CPU model, logical CPUs (all and usable), kernel, Python, package versions, load, git state."""
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {"cpu_model": _cpu_model(), "nproc": os.cpu_count(),
            "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
            "kernel": platform.release(), "python": platform.python_version(),
            "implementation": platform.python_implementation(),
            "packages": {name: _version(name) for name in PACKAGES},
            "load_average_start": load_average(),
            "git_commit": (_git("rev-parse", "--short", "HEAD") or "").strip() or None,
            "git_modified": [line[3:] for line in status.splitlines()] if status else []}


def fifo_permitted(priority: int) -> tuple[bool, str]:
    """Whether SCHED_FIFO at ``priority`` is granted here (probed and undone); the verdict."""
    from hydrahil.runtime.host import APPLIED, prepare_realtime, release_realtime

    if priority <= 0:
        return False, "not requested (--rt-priority 0)"
    tuning = prepare_realtime(gc_freeze=False, fifo_priority=priority)
    release_realtime(tuning)
    return tuning["fifo"] == APPLIED, tuning["fifo"]
