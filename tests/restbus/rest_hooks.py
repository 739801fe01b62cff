"""Hooks the rest-bus tests load by file name (``rest_hooks.py:function``)."""
from __future__ import annotations


def request_steps(time: float, signals: dict) -> dict:
    """``Request`` 0 before 0.5 s, 1 until 0.52 s, then 2."""
    return {"Request": 0 if time < 0.5 - 1e-9 else (1 if time < 0.52 - 1e-9 else 2)}


def speed_ramp(time: float, signals: dict) -> dict:
    """``EngineSpeed`` rising 1000 rpm/s from its start value."""
    return {"EngineSpeed": 800.0 + 1000.0 * time}


def xor_checksum(data: bytes) -> int:
    """XOR of the first seven bytes."""
    value = 0
    for byte in data[:7]:
        value ^= byte
    return value


def raises(time: float, signals: dict) -> dict:
    """A hook that fails."""
    raise RuntimeError("sensor table missing")


def wrong_signal(time: float, signals: dict) -> dict:
    """A hook that returns a signal its message lacks."""
    return {"NoSuchSignal": 1.0}
