"""The compiled loop's tables of a spec (:meth:`hydrahil.run_spec.RunSpec.nodes` read once),
built once per configuration, or why the spec does not qualify."""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from hydrahil.sim.compiled.codec import (
    COMMAND,
    CONTROLLER_SIGNALS,
    PLANT_SIGNALS,
    SPEED_COMMAND,
    VOLTAGE,
    CodecTables,
    codec_tables,
)
from hydrahil.sim.compiled.e2e import E2ETables
from hydrahil.sim.compiled.fmu_plant import clock_function
from hydrahil.sim.compiled.laws import LawTables, law_tables
from hydrahil.sim.compiled.link import WireTables
from hydrahil.sim.compiled.loop import (
    PLANT_EHA,
    PLANT_FMU,
    PLANT_PUMP_CYLINDER,
    PLANT_VALVE_CYLINDER,
    NodeTables,
    engine,
)

#: A :class:`hydrahil.run_spec.RunSpec` (run_spec/ sits above sim/: not imported here).
RunSpec = Any

_plans: dict[str, CompiledPlan | str] = {}


@dataclass
class CompiledPlan:
    """Everything of a configuration that does not change from run to run (tables of the
    matrix, the link's bits, the nodes' timing, the law, the reference), and the nodes it
    was read from."""

    codec: CodecTables
    e2e: E2ETables
    wire: WireTables
    nodes: NodeTables
    law: LawTables
    plant_node: Any
    controller_node: Any


def _plan_key(spec: RunSpec) -> str:
    """The spec without what changes from run to run (plant parameters and start, the link, the
    law's gains: a gain search's candidates share one plan)."""
    gains = spec.law_gains()
    settings = {name: None if name in gains else value for name, value in spec.law_settings.items()}
    varying = {"params": {}, "x0": 0.0, "link": type(spec.link)(), "law_settings": settings}
    # the fields read, not a new RunSpec made: that one would load its binding's DBC and FMU again
    return repr([(f.name, varying.get(f.name, getattr(spec, f.name))) for f in fields(spec)])


def compiled_plan(spec: RunSpec) -> CompiledPlan | str:
    """The compiled loop's tables for ``spec`` (cached per configuration), or why it does not qualify."""
    if spec.link.bitrate is None:  # the link is not part of the cache key
        return "an ideal link (no bit rate)"
    if spec.reference is not None and not isinstance(spec.reference, str):  # its repr is no key
        return "a made reference (not a step or multistep text)"
    key = _plan_key(spec)
    plan = _plans.get(key)
    if plan is None:
        plan = _plans[key] = _build_plan(spec)
    if isinstance(plan, str):
        return plan
    if engine() is None:  # asked each time: HYDRAHIL_JIT may change
        return "numba missing or HYDRAHIL_JIT=0"
    return plan


def _build_plan(spec: RunSpec) -> CompiledPlan | str:
    from hydrahil.bus import link as link_model
    from hydrahil.controllers.flatness import FlatnessLaw
    from hydrahil.controllers.ndc import NeuralDisturbanceObserverControl
    from hydrahil.controllers.robust_pi import RobustPI, RobustPIPrinted
    from hydrahil.matrix.crc import CRC_TABLES
    from hydrahil.nodes.controller_node import ControllerNode
    from hydrahil.nodes.plant_node import PlantNode
    from hydrahil.plants.eha import EHAPlant
    from hydrahil.plants.pump_cylinder import PumpCylinderPlant
    from hydrahil.plants.valve_cylinder import ValveCylinderPlant

    if spec.faults:
        return "faults are injected (node engine)"
    if (spec.binding is not None and not spec.uses_fmu) or spec.device != "native" or spec.topology is not None:
        return "not the drive's own matrix with one plant node"
    if not spec.record or spec.duration_s is None:
        return "a run without a trace or a duration"
    plant, controller = spec.nodes()
    if type(plant) is not PlantNode or type(controller) is not ControllerNode:
        return "nodes other than the native plant and controller"
    law = controller.law
    if spec.uses_fmu:
        why = _fmu_refusal(plant, controller)
        if why is not None:
            return why
        plant_kind, command_slot = PLANT_FMU, COMMAND
    elif type(plant.plant) is ValveCylinderPlant and type(law) in (RobustPI, RobustPIPrinted):
        plant_kind, command_slot = PLANT_VALVE_CYLINDER, COMMAND
    elif type(plant.plant) is EHAPlant and type(law) is FlatnessLaw:
        plant_kind, command_slot = PLANT_EHA, VOLTAGE
    elif type(plant.plant) is PumpCylinderPlant and type(law) is NeuralDisturbanceObserverControl:
        plant_kind, command_slot = PLANT_PUMP_CYLINDER, SPEED_COMMAND
    else:
        return ("a drive or law other than the valve cylinder's robust-pi or robust-pi-printed, "
                "the EHA's flatness or the pump cylinder's ndc")
    if plant.stages or controller.stages or plant.phase_s is not None:
        return "nodes with stages or a phase"
    if controller.pairing_window_s is not None:
        return "a pairing window"
    laws = law_tables(law, controller.reference)
    if isinstance(laws, str):
        return laws
    if plant.status_codec is None or controller.status_codec is None:
        return "a matrix without status messages"
    messages: list[tuple[Any, tuple[str, ...], int]] = [(c, PLANT_SIGNALS, plant.every[c.name]) for c in plant.sensor_codecs]
    messages.append((plant.status_codec, PLANT_SIGNALS, plant.every[plant.status_codec.name]))
    messages += [(c, CONTROLLER_SIGNALS, 1) for c in controller.command_codecs]
    messages.append((controller.status_codec, CONTROLLER_SIGNALS, controller.every[controller.status_codec.name]))
    if [c.name for c in controller.rx] != [c.name for c in plant.sensor_codecs] or \
            [c.name for c in plant.rx] != [c.name for c in controller.command_codecs]:
        return "nodes that listen to other messages"
    if spec.uses_fmu:  # the binding onto the drive's own matrix, signal for signal: its messages' own codecs
        statuses = (plant.status_codec, controller.status_codec)
        messages = [(_unbound(c, c in statuses), slots, every) for c, slots, every in messages]
    codec = codec_tables([(c, slots) for c, slots, _ in messages], CRC_TABLES)
    if isinstance(codec, str):
        return codec
    listened = [c.name for c in controller.rx + plant.rx]
    wire = WireTables(
        np.array([link_model._classic_header(c.frame_id, c.is_extended_id, False, c.length) for c, _, _ in messages],
                 dtype=np.int64),
        np.array([link_model._arbitration_key(c.frame_id, c.is_extended_id, False) for c, _, _ in messages],
                 dtype=np.int64),
        np.array([c.name in listened for c, _, _ in messages], dtype=np.bool_),
        np.array(link_model._CRC15, dtype=np.int64), np.array(link_model._STUFF8, dtype=np.int64),
        np.array(link_model._STUFF7, dtype=np.int64))
    e2e = E2ETables(
        np.array([c.cycle_s for c, _, _ in messages], dtype=float),
        np.array([[c.check_config["max_delta_counter_init"], c.check_config["sync_counter_init"],
                   c.check_config["max_no_new_or_repeated_data"]] for c, _, _ in messages], dtype=np.int64))
    nodes = NodeTables(plant_kind, command_slot, np.array([every for _, _, every in messages], dtype=np.int64), len(plant.sensor_codecs),
                       len(controller.command_codecs), plant.period_s * 1.0, plant.timeout_ticks,
                       controller.period_s * 1.0, controller.trigger == "event", controller.stale_after_s)
    return CompiledPlan(codec, e2e, wire, nodes, laws, plant, controller)


def _fmu_refusal(plant: Any, controller: Any) -> str | None:
    """Why the compiled loop does not run the FMU plant of ``plant`` under ``controller``'s law
    (None: it does: a co-simulation FMU, or a model-exchange one on the RK4 substeps, with the
    valve command as its one input, behind the valve cylinder's robust-pi or robust-pi-printed)."""
    from hydrahil.controllers.robust_pi import RobustPI, RobustPIPrinted

    fmu = plant.plant
    if type(controller.law) not in (RobustPI, RobustPIPrinted):
        return "an FMU plant under a law other than the valve cylinder's robust-pi or robust-pi-printed"
    if fmu.solver == "cvode":
        return "a model-exchange FMU on FMPy's CVode (the compiled loop integrates by RK4 substeps)"
    if [v.role for v in fmu.variables.commands] != ["ValveCommand"]:
        return "an FMU whose inputs are other than the one valve command"
    if any(v.role not in PLANT_SIGNALS for v in fmu.variables.outputs):
        return "an FMU output the compiled loop has no sensor slot for"
    if not clock_function():
        return "no clock_gettime in this platform's C library (the FMU's steps are timed)"
    return None


def _unbound(codec: Any, status: bool) -> Any:
    """The DBC message's own codec under a binding's ``codec`` that binds every signal by its own
    name and unit, its encode and decode then giving the same bits and values; else ``codec``
    itself, which :func:`~hydrahil.sim.compiled.codec.codec_tables` refuses. A ``status``
    message's signals pass through unbound: its sender gives every one by its DBC name."""
    from hydrahil.matrix.binding import BoundMessageCodec

    if type(codec) is not BoundMessageCodec or (codec.passthrough and not status):
        return codec
    if all(s.name == s.dbc_signal and s.factor == 1.0 for s in codec.bound):
        return codec.inner
    return codec
