"""The ``vcan`` marker: tests on a real SocketCAN ``vcan0``, skipped where there is none.

The host kernel here has no CAN, so these tests run inside a QEMU guest started by
``bash tests/vcan/run``; in the normal suite they are collected and skipped.
"""
from __future__ import annotations

import os
import socket

import pytest

CHANNEL = "vcan0"


def vcan_missing_reason(channel: str = CHANNEL) -> str | None:
    """Why ``channel`` cannot be used as a SocketCAN bus, or None when it can."""
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no socket.AF_CAN"
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError as exc:
        return f"no SocketCAN in this kernel ({exc.strerror}); run 'bash tests/vcan/run'"
    if not os.path.exists(f"/sys/class/net/{channel}"):
        return f"no {channel} interface here; run 'bash tests/vcan/run' (boots a kernel with {channel})"
    return None


def pytest_collection_modifyitems(config, items):
    reason = None
    checked = False
    for item in items:
        if item.get_closest_marker("vcan") is None:
            continue
        if not checked:
            reason, checked = vcan_missing_reason(), True
        if reason is not None:
            item.add_marker(pytest.mark.skip(reason=reason))
