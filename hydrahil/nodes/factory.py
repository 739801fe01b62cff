"""Building nodes from names: drive, CAN matrix (contract-checked), plant and law."""
from __future__ import annotations

from pathlib import Path

from hydrahil.drives import Drive, get_drive
from hydrahil.errors import DbcError
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.matrix.contract import check_contract
from hydrahil.nodes.controller_node import ControllerNode, ReferenceFunction
from hydrahil.nodes.plant_node import PlantNode


def load_matrix(drive: Drive, dbc: str | Path | None = None) -> MatrixCodec:
    """The drive's CAN matrix (or ``dbc``), checked against the drive's contract."""
    codec = MatrixCodec(dbc or drive.dbc)
    check_contract(codec, drive.contract, drive.exclusive)
    for name in (*drive.sensor_messages, *drive.command_messages, drive.plant_status, drive.controller_status):
        if name is not None and name not in codec.by_name:
            raise DbcError(f"{codec.path.name}: message {name} is missing")
    return codec


def build_plant_node(model: str | Drive = "valve-cylinder", dbc: str | Path | None = None, timeout_cycles: int = 3,
                     params: dict | None = None, x0: float = 0.0, record: bool = True,
                     codec: MatrixCodec | None = None) -> PlantNode:
    """A plant emulator node for ``model`` (a name or a :class:`Drive`) with optional parameter overrides.

    ``codec``: the matrix already loaded by :func:`load_matrix` (else ``dbc`` is loaded).
    """
    drive = model if isinstance(model, Drive) else get_drive(model)
    codec = codec or load_matrix(drive, dbc)
    plant = drive.make_plant(params=params or {}, x0=x0)
    return PlantNode(drive, codec, plant, timeout_cycles=timeout_cycles, record=record)


def build_controller_node(model: str | Drive = "valve-cylinder", law: str | None = None,
                          reference: str | ReferenceFunction | None = None, dbc: str | Path | None = None, cycle_s: float | None = None, trigger: str = "event",
                          stale_cycles: int = 3, law_options: dict | None = None,
                          record: bool = True, codec: MatrixCodec | None = None,
                          pairing_window_s: float | None = None, pairing: str = "window") -> ControllerNode:
    """A controller node for ``model`` running ``law`` and ``reference`` (the drive's defaults when None).

    ``codec``: the matrix already loaded by :func:`load_matrix` (else ``dbc`` is loaded);
    ``pairing_window_s``, ``pairing``: see :class:`ControllerNode`.
    """
    from hydrahil.controllers import make_law
    from hydrahil.controllers.references import parse_reference

    drive = model if isinstance(model, Drive) else get_drive(model)
    codec = codec or load_matrix(drive, dbc)
    if cycle_s is None:
        cycle_s = max(codec.by_name[n].cycle_s for n in drive.command_messages)
    if reference is None:
        reference = drive.default_reference
    ref = parse_reference(reference) if isinstance(reference, str) else reference
    control_law = make_law(law or drive.default_law, drive, cycle_s, **(law_options or {}))
    return ControllerNode(drive, codec, control_law, ref, trigger=trigger,
                          stale_cycles=stale_cycles, record=record, pairing_window_s=pairing_window_s,
                          pairing=pairing)
