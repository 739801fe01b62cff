"""The commands' CANopen paths (``--device cia408`` / ``cia402``): devices, master, and both in one demo."""
from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import replace
from typing import TYPE_CHECKING

from hydrahil.commands import common
from hydrahil.errors import ConfigError
from hydrahil.metrics.report import timing_summary, tracking_summary
from hydrahil.nodes.plant_engine import PlantEngine
from hydrahil.run_spec import RunSpec

if TYPE_CHECKING:   # the CANopen parts load with their commands (optional in a build)
    from hydrahil.devices.canopen_master import CanopenMaster
    from hydrahil.runtime.realtime import TickStats


def master_summary(master: CanopenMaster, stats: TickStats, horizon_s: float | None = None) -> dict:
    """The CANopen master's summary: its counts and reactions, tick timing and tracking figures."""
    return {**master.summary(), **timing_summary(stats, master), **tracking_summary(master, horizon_s)}


def device_summaries(devices: dict, stats: dict) -> dict:
    """Per device node: its own summary (NMT state, SDO, PDO, EMCY counts) and its cycles."""
    return {name: {**node.summary(), "cycles": stats[name].ticks} for name, node in devices.items()}


def warn_eds(devices: dict) -> None:
    """One ``warning:`` line on stderr for each value a maker's EDS left to the profile."""
    for node in devices.values():
        for line in getattr(node, "eds_warnings", ()):
            print(f"warning: {line}", file=sys.stderr)


def law_ran(master: CanopenMaster) -> None:
    """A run whose law never stepped did not do its job: a :class:`BusError` saying how far it got."""
    from hydrahil.errors import BusError

    if master.steps == 0:
        reached = ", ".join(master.phase_reached) or "no phase of operation"
        raise BusError(f"the law never ran: {master.fault or 'the devices never gave a complete set of signals'}"
                       f" (reached: {reached})")


def run_devices(spec: RunSpec, args: argparse.Namespace) -> int:
    """``hydrahil plant --device ...``: the device and its encoder, one thread and bus each."""
    from hydrahil.runtime.inprocess import run_nodes

    devices = spec.canopen_devices()
    warn_eds(devices)
    first = next(iter(devices.values()))
    status = common.status_line(args, "plant", first, "the master")
    status.say(f"started, CANopen {spec.device} devices at node IDs "
               f"{', '.join(str(node.node_id) for node in devices.values())}, waiting for the master's NMT")
    with spec.frame_logger(devices) as logger, common.stop_on_signals() as stop, status:
        with spec.host.applied() as host:
            stats = run_nodes(devices, spec.duration_s, logger=logger, stop=stop, logged=next(iter(devices)),
                              open_one=spec.bus.open)
    summary = {"role": "canopen-devices", "device": spec.device, "model": spec.model,
               "nodes": {name: node.node_id for name, node in devices.items()}, "host": host,
               "devices": device_summaries(devices, stats)}
    common.emit_summary(summary, args.json, "plant")
    return 0


def write_eds(spec: RunSpec, directory: str) -> int:
    """``hydrahil plant --device ... --write-eds DIR``: the device's and its encoder's EDS files,
    as shipped (COB-IDs as ``$NODEID`` formulas), into ``directory``; one line per file."""
    import shutil
    from pathlib import Path

    from hydrahil.devices.eds import eds_path
    from hydrahil.run_spec import CANOPEN_EDS

    target = Path(directory)
    ids = spec.canopen_node_ids()
    try:
        target.mkdir(parents=True, exist_ok=True)
        for role, name in zip(("device", "encoder"), CANOPEN_EDS[spec.device], strict=False):
            written = target / f"{name}.eds"
            shutil.copyfile(eds_path(name), written)
            print(f"{written}  (node ID {ids[role]})")
    except OSError as exc:
        raise ConfigError(f"cannot write the EDS files to {directory}: {exc.strerror or exc}") from None
    return 0


def run_master(spec: RunSpec, args: argparse.Namespace) -> int:
    """``hydrahil controller --device ...``: configure the devices on the bus, then run the master."""
    from hydrahil.devices.config_exchange import NotifierExchange

    master = spec.canopen_master()
    status = common.status_line(args, "controller", master, "the devices")
    ids = ", ".join(str(node_id) for node_id in master.node_ids.values())

    def configure(bus):
        status.say(f"configuring the {spec.device} devices at node IDs {ids} over SDO: waiting for their "
                   f"answers (they run in 'hydrahil plant --device {spec.device}' on the same bus)")
        master.configure(NotifierExchange(bus))

    stats, host = common.run_on_bus(spec, master, status, before=configure)
    common.emit_summary({**master_summary(master, stats), "host": host}, args.json, "controller")
    law_ran(master)
    return 0


def run_demo(spec: RunSpec) -> tuple[dict, PlantEngine, CanopenMaster]:
    """``hydrahil demo --device ...``: the devices and the master on either clock; the summary,
    the plant node of the device (its ``engine``, which integrates and traces the plant) and
    the master, for the plot."""
    summary, device, master = lockstep_demo(spec) if spec.clock == "virtual" else wall_clock_demo(spec)
    engine = getattr(device, "engine", None)
    assert isinstance(engine, PlantEngine), "the CiA 408 valve and the CiA 402 drive hold a plant engine"
    return summary, engine, master


def lockstep_demo(spec: RunSpec) -> tuple[dict, object, CanopenMaster]:
    """Lockstep run over CANopen, and ITSE beside the native matrix's and the ideal loop's."""
    from hydrahil.lockstep_run import run_canopen, run_lockstep
    from hydrahil.study import ideal_itse, run_tracking

    run = run_canopen(spec, progress=common.progress_callback())
    duration, master = spec.duration_s, run.master
    assert duration is not None  # a virtual-clock RunSpec has one
    native = run_lockstep(replace(spec, device="native", node_id=None, encoder_node_id=None, log=None),
                          compiled=False)
    itse_native = run_tracking(native, horizon_s=duration)["itse"]
    itse_ideal = None
    if spec.drive.name == "valve-cylinder":
        reference = spec.reference or spec.drive.default_reference
        reference = reference if isinstance(reference, str) else reference.text
        itse_ideal = ideal_itse(spec.law_name, master.period_s * 1e3, reference, duration)
    figures = master_summary(master, run.stats["controller"], horizon_s=duration)
    itse = figures["itse"]
    summary = {"model": spec.model, "device": spec.device, "duration_s": duration,
               "bus": f"modelled {spec.link.bitrate} bit/s, seed {spec.link.seed}",
               "itse_canopen": itse, "itse_native_matrix": itse_native, "itse_ideal": itse_ideal,
               "itse_canopen_to_native": itse / itse_native if itse_native else None,
               "itse_canopen_to_ideal": itse / itse_ideal if itse_ideal else None,
               "bus_load_measured": run.link.busy_time_s / duration, "frames_dropped": run.link.dropped,
               "lockstep_realtime_factor": duration / run.wall_s, **figures,
               "devices": device_summaries(run.devices, run.stats)}
    return summary, next(iter(run.devices.values())), master


def wall_clock_demo(spec: RunSpec) -> tuple[dict, object, CanopenMaster]:
    """Real-time run on python-can's in-process bus: the devices in their threads, the master
    configuring them over a notifier, then in its own real-time loop (``--log`` records the
    frames the master sends and receives in operation)."""
    from hydrahil.bus.transport import open_bus
    from hydrahil.devices.config_exchange import NotifierExchange
    from hydrahil.runtime.inprocess import run_nodes
    from hydrahil.runtime.realtime import SHARED_SPIN_S, run_realtime

    channel = f"hydrahil-canopen-{time.monotonic_ns()}"
    devices, master = spec.canopen_devices(), spec.canopen_master()
    stop, device_stats, errors = threading.Event(), {}, []

    def run_devices_thread():
        try:
            device_stats.update(run_nodes(devices, None, channel=channel, stop=stop))
        except BaseException as exc:  # surfaced in the caller's thread
            errors.append(exc)

    thread = threading.Thread(target=run_devices_thread, name="canopen-devices")
    bus = open_bus("virtual", channel)
    thread.start()
    try:
        with spec.frame_logger({**devices, "controller": master}) as logger, common.stop_on_signals() as interrupted:
            master.configure(NotifierExchange(bus))
            stats = run_realtime(master, bus, spec.duration_s, interrupted, spin_s=SHARED_SPIN_S, logger=logger)
    finally:
        stop.set()
        thread.join()
        bus.shutdown()
    if errors:
        raise errors[0]
    figures = master_summary(master, stats, horizon_s=spec.duration_s)
    summary = {"model": spec.model, "device": spec.device, "duration_s": spec.duration_s,
               "bus": "virtual (in-process, wall clock)", "itse_canopen": figures["itse"], **figures,
               "devices": device_summaries(devices, device_stats)}
    return summary, next(iter(devices.values())), master
