"""CPU cost per frame of the codec and per cycle of the plant node (timeit medians, thread CPU time).

Encode is :meth:`MessageCodec.encode` (saturation, quantisation, alive counter, CRC);
decode is :meth:`FrameInbox.accept` (length, CRC and counter check, then decode). The
baseline, measured alongside, is cantools' own ``Message.encode``/``decode`` plus
``compute_profile2_crc`` (``compute_profile5_crc`` for a profile-5 message) on the same frames. The plant cycle is one
:meth:`PlantNode.on_tick` at 1 ms with a moving command (integration, sensors, encode of
the due frames, status, trace), its send a no-op.
"""
from __future__ import annotations

import itertools
import math
import statistics
import time
import timeit

from cantools.autosar import compute_profile2_crc, compute_profile5_crc

from bench.nodes import plant_at
from hydrahil.matrix.codec import FrameInbox
from hydrahil.matrix.e2e_profiles import COUNTER_MODULO

#: Messages sent every cycle of the loop (three sensor frames, one command frame).
CYCLIC = ("PlantMotion", "PlantPressure", "PlantSpool", "ValveCommandFrame")
MID_STROKE_M = 0.25
SAMPLE_VALUES = {"PistonPosition": 0.123456, "PistonVelocity": -0.0321, "PressureA": 85.43, "PressureB": 61.07,
                 "SpoolPosition": 12.34, "ValveCommand": -7.89}


def median_call_s(fns: dict, number: int, repeat: int, timer=time.thread_time) -> dict[str, float]:
    """Median over ``repeat`` timeit runs of the time per call of each of ``fns`` [s].

    Timed in CPU time of the calling thread by default (time the host gives to other
    jobs is not counted). The runs of the callables alternate, so that a change of load
    on the host falls on all of them alike and their ratios hold.
    """
    timers = {name: timeit.Timer(fn, timer=timer) for name, fn in fns.items()}
    runs = {name: [] for name in fns}
    for _ in range(repeat):
        for name, timer in timers.items():
            runs[name].append(timer.timeit(number) / number)
    return {name: statistics.median(times) for name, times in runs.items()}


def _frames(codec) -> list[bytes]:
    """One counter cycle of consecutive payloads of ``codec`` (16 in profile 2, 256 in profile 5):
    cycled through, each frame is the next one's predecessor."""
    return [codec.encode(SAMPLE_VALUES) for _ in range(COUNTER_MODULO[codec.profile])]


def _codec_calls(codec) -> tuple[dict, FrameInbox]:
    """The four timed calls on ``codec``'s message (hydrahil's encode and decode, cantools' with
    the CRC), and the inbox the decode goes through."""
    values = {k: SAMPLE_VALUES[k] for k in codec.signal_names}
    frames = _frames(codec)
    cycle = itertools.cycle(frames)
    inbox = FrameInbox([codec])
    frame_id = codec.frame_id
    message, data_id = codec.message, codec.data_id
    raw = {codec.crc_name: 0, codec.counter_name: 1, **values}
    frame = frames[0]

    crc = compute_profile5_crc if codec.profile == 5 else compute_profile2_crc

    def cantools_encode():
        payload = bytearray(message.encode(raw, scaling=True, strict=True))
        payload[0] = crc(bytes(payload), data_id) & 0xFF
        return payload

    def cantools_decode():
        crc(frame, data_id)
        return message.decode(frame, decode_choices=False, scaling=True)

    return {"encode": lambda: codec.encode(values),
            "decode": lambda: inbox.accept(frame_id, codec.is_extended_id, next(cycle)),
            "cantools_encode": cantools_encode, "cantools_decode": cantools_decode}, inbox


def codec_costs(matrix, repeat: int = 7, number: int = 2000) -> dict:
    """Per-frame encode and decode cost [us] of the cyclic messages of ``matrix``, and the cantools baseline."""
    per_message = {}
    for name in CYCLIC:
        codec = matrix.by_name[name]
        calls, inbox = _codec_calls(codec)
        accepted = inbox.accepted
        t = median_call_s(calls, number, repeat)
        if inbox.accepted == accepted or sum(inbox.rejected.values()):
            raise RuntimeError(f"{name}: frames rejected by the inbox during the decode benchmark")
        per_message[name] = {f"{k}_us": v * 1e6 for k, v in t.items()}
        per_message[name]["path"] = "cantools" if getattr(codec, "fallback_reason", None) else "precompiled"

    def mean(key):
        return statistics.fmean(m[key] for m in per_message.values())

    encode, decode = mean("encode_us"), mean("decode_us")
    return {"encode_us": encode, "decode_us": decode,
            "cantools_encode_us": mean("cantools_encode_us"), "cantools_decode_us": mean("cantools_decode_us"),
            "encode_to_cantools": encode / mean("cantools_encode_us"),
            "decode_to_cantools": decode / mean("cantools_decode_us"),
            "loop_codec_us_per_cycle": sum(m["encode_us"] + m["decode_us"] for m in per_message.values()),
            "per_message": per_message, "repeat": repeat, "number": number}


def plant_costs(repeat: int = 7, number: int = 1000) -> dict:
    """Cost of one plant cycle at 1 ms [us]: the whole tick and the integration alone.

    The command holds the piston near mid-stroke (proportional, 20 %/mm) with a +-10 %
    sine over 200 cycles on top, so the plant keeps moving and stays off its end stops.
    """
    node = plant_at(1e-3, timeout_cycles=10**6, x0=MID_STROKE_M)
    node.start(0.0, lambda msg: None)
    plant = node.plant
    wave = itertools.cycle([10.0 * math.sin(2 * math.pi * k / 200) for k in range(200)])

    def command():
        percent = 2e4 * (MID_STROKE_M - plant.state[0]) + next(wave)
        return {"ValveCommand": max(-100.0, min(100.0, percent))}

    now = [0.0]

    def tick():
        node.pending = command()
        now[0] += 1e-3
        node.on_tick(now[0])

    def advance():
        plant.apply_command(command())
        plant.advance(1e-3)

    t = median_call_s({"tick": tick, "advance": advance}, number, repeat)
    return {"plant_step_us": t["tick"] * 1e6, "plant_advance_us": t["advance"] * 1e6,
            "substeps_last": getattr(plant, "substeps_used", None), "ticks_run": node.ticks,
            "end_stop_hit": bool(getattr(plant, "end_stop", False)),
            "repeat": repeat, "number": number}
