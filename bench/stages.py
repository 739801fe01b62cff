"""Per-cycle cost of each stage of the controller's path and of the plant's tick [us].

Each stage is the node's own function run on real frames: a plant node runs the loop
with a controller node for a while, then the sensor frames of the next cycles are fed
to each stage in turn (``perf_counter_ns`` around a loop over all of them, divided by
their number): receive (python-can ``virtual`` ``recv`` of a queued frame), check (the
E2E state machine), decode, law (reference and law step), encode (saturate, quantise,
pack, counter and CRC), protect (the CRC alone, part of encode), send (``can.Message``
and ``virtual`` ``send``), record (the node's per-step record). ``node`` is one whole
sensor set through :meth:`ControllerNode.on_frame` with a no-op send; ``dispatch`` is
what ``node`` costs beyond its stages. Plant: the whole tick and ``plant.advance``
alone (:func:`bench.cost.plant_costs`).
"""
from __future__ import annotations

import time

import can

from bench.cost import plant_costs
from bench.nodes import NodeTemplates
from hydrahil.bus.transport import open_bus
from hydrahil.matrix.crc import profile2_crc

WARM_CYCLES = 300


def _per_call_us(fn, items) -> float:
    start = time.perf_counter_ns()
    for item in items:
        fn(item)
    return (time.perf_counter_ns() - start) / len(items) / 1e3


def _loop(plant, controller, cycles: int, first: int) -> list[list]:
    """Run plant and controller for ``cycles`` 1 ms cycles; the sensor frames of each cycle."""
    sent_p, sent_c = [], []
    plant._send, controller._send = sent_p.append, sent_c.append
    rx = {c.frame_id for c in controller.rx}
    sets = []
    for k in range(first, first + cycles):
        now = k * 1e-3
        sent_p.clear()
        plant.on_tick(now)
        sensors = [m for m in sent_p if m.arbitration_id in rx]
        sets.append(sensors)
        for m in sensors:
            controller.on_frame(m, now + 1e-4)
        controller.on_tick(now + 2e-4)
        for m in sent_c:
            plant.on_frame(m, now + 3e-4)
        sent_c.clear()
    return sets


def stage_costs(cycles: int = 2000, templates: NodeTemplates | None = None) -> dict:
    """Cost per cycle of each controller stage and of the plant tick [us] (see the module text)."""
    templates = templates or NodeTemplates()
    plant, controller = templates.pair()
    plant.start(0.0, lambda m: None)
    controller.start(0.0, lambda m: None)
    _loop(plant, controller, WARM_CYCLES, 1)
    k0 = WARM_CYCLES + 1
    sets = _loop(plant, controller, cycles, k0)  # to be replayed: the controller has seen them
    frames = [m for s in sets for m in s]
    per_set = len(frames) / len(sets)
    fresh = templates.controller()
    fresh.start(0.0, lambda m: None)
    codecs = {c.frame_id: c for c in fresh.rx}
    entries = {c.frame_id: fresh.inbox._entries[c.frame_id, c.is_extended_id][1] for c in fresh.rx}
    costs: dict[str, float] = {}

    channel = f"bench-stages-{time.monotonic_ns()}"
    tx, rx = open_bus("virtual", channel), open_bus("virtual", channel)
    try:
        for m in frames:
            tx.send(m)
        costs["receive"] = per_set * _per_call_us(lambda _: rx.recv(0.0), frames)
        command = controller.command_codecs[0]
        payloads = [command.encode(controller.zero_command) for _ in range(len(sets))]
        costs["send"] = _per_call_us(lambda p: tx.send(can.Message(
            arbitration_id=command.frame_id, is_extended_id=command.is_extended_id, data=p)), payloads)
        while rx.recv(0.0) is not None:
            pass
    finally:
        tx.shutdown()
        rx.shutdown()
    costs["check"] = per_set * _per_call_us(lambda m: entries[m.arbitration_id].check(m.data, m.timestamp), frames)
    costs["decode"] = per_set * _per_call_us(lambda m: codecs[m.arbitration_id].decode(m.data), frames)
    signals = dict(controller.signals)
    law, reference = fresh.law, fresh.reference
    times = [k * 1e-3 for k in range(len(sets))]
    commands = law.step(signals, reference(0.0))
    costs["law"] = _per_call_us(lambda t: law.step(signals, reference(t)), times)
    costs["encode"] = _per_call_us(lambda _: command.encode(commands), times)
    costs["protect"] = _per_call_us(lambda p: profile2_crc(p, command.data_id), payloads)
    steps = [(t, reference(t)) for t in times]
    costs["record"] = _per_call_us(lambda s: fresh.record_step(s[0], s[1], signals, commands), steps)

    node = templates.controller()
    node.start(0.0, lambda m: None)
    replay = _replay_sets(sets, k0)
    costs["node"] = _per_call_us(lambda s: [node.on_frame(m, t) for m, t in s], replay)
    stages = ("receive", "check", "decode", "law", "encode", "send", "record")
    costs["dispatch"] = costs["node"] - sum(costs[s] for s in stages if s not in ("receive", "send"))
    plant_cost = plant_costs(repeat=3, number=500)
    return {"controller_us": costs, "sensor_frames_per_cycle": per_set,
            "plant_tick_us": plant_cost["plant_step_us"], "plant_advance_us": plant_cost["plant_advance_us"],
            "plant_tick_body_us": plant_cost["plant_step_us"] - plant_cost["plant_advance_us"]}


def _replay_sets(sets, k0: int) -> list[list]:
    return [[(m, (k0 + i) * 1e-3 + 1e-4) for m in s] for i, s in enumerate(sets)]


def format_stages(result: dict) -> str:
    """The stage costs as two lines."""
    c = result["controller_us"]
    order = ("receive", "check", "decode", "law", "encode", "protect", "send", "record", "dispatch", "node")
    line = "  ".join(f"{k} {c[k]:.1f}" for k in order)
    return (f"controller per cycle [us] ({result['sensor_frames_per_cycle']:g} sensor frames; protect is "
            f"part of encode; node = on_frame of one set, send a no-op): {line}\n"
            f"plant per 1 ms tick [us]: whole tick {result['plant_tick_us']:.1f}  advance (physics) "
            f"{result['plant_advance_us']:.1f}  tick body {result['plant_tick_body_us']:.1f}")


def median_stage_costs(repeat: int = 5, cycles: int = 2000) -> dict:
    """:func:`stage_costs` ``repeat`` times; the median of each figure [us]."""
    import statistics

    runs = [stage_costs(cycles) for _ in range(repeat)]
    result = dict(runs[0])
    result["controller_us"] = {k: statistics.median(r["controller_us"][k] for r in runs) for k in runs[0]["controller_us"]}
    for key in ("plant_tick_us", "plant_advance_us", "plant_tick_body_us"):
        result[key] = statistics.median(r[key] for r in runs)
    return result


def main(argv=None) -> None:
    """``python -m bench.stages [--repeat N] [--cycles N]``: the stage costs, medians of the repeats."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m bench.stages", description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="repeats; medians are printed (default 5)")
    parser.add_argument("--cycles", type=int, default=2000, help="cycles fed to each stage (default 2000)")
    args = parser.parse_args(argv)
    print(format_stages(median_stage_costs(max(1, args.repeat), max(10, args.cycles))))


if __name__ == "__main__":
    main()
