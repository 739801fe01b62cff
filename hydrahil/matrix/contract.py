"""The CAN-matrix contract: signal names, units and resolutions other tools rely on."""
from __future__ import annotations

from dataclasses import dataclass

from hydrahil.errors import DbcError
from hydrahil.matrix.codec import MatrixCodec


@dataclass(frozen=True)
class SignalContract:
    """One contract signal: who sends it, its unit and the coarsest allowed resolution."""

    name: str
    sender: str           # "plant" or "controller"
    unit: str
    resolution: float     # largest allowed scale factor [unit]
    minimum: float | None = None  # range the DBC must at least cover [unit]
    maximum: float | None = None


def check_contract(codec: MatrixCodec, contract: tuple[SignalContract, ...],
                   exclusive: tuple[str, ...] = ()) -> None:
    """Raise :class:`DbcError` when ``codec``'s DBC breaks ``contract``.

    ``exclusive`` names signals that must travel in a message holding nothing else
    but its E2E fields.
    """
    where = codec.path.name
    for item in contract:
        message = codec.message_for_signal(item.name)
        signal = message.message.get_signal_by_name(item.name)
        if (signal.unit or "") != item.unit:
            raise DbcError(f"{where}: signal {item.name} has unit {signal.unit!r}, contract says {item.unit!r}")
        if abs(signal.scale) > item.resolution * (1 + 1e-9):
            raise DbcError(f"{where}: signal {item.name} resolution {signal.scale} {item.unit} "
                           f"is coarser than the contract's {item.resolution}")
        if item.minimum is not None and (signal.minimum is None or signal.minimum > item.minimum):
            raise DbcError(f"{where}: signal {item.name} range must reach down to {item.minimum}")
        if item.maximum is not None and (signal.maximum is None or signal.maximum < item.maximum):
            raise DbcError(f"{where}: signal {item.name} range must reach up to {item.maximum}")
        if message.cycle_s <= 0:
            raise DbcError(f"{where}: message {message.name} carrying {item.name} has no GenMsgCycleTime")
        if any(s.is_multiplexer or s.multiplexer_ids for s in message.message.signals):
            raise DbcError(f"{where}: message {message.name} carrying {item.name} is multiplexed; "
                           "contract signals travel in plain cyclic messages")
    for name in exclusive:
        message = codec.message_for_signal(name)
        if message.signal_names != (name,):
            raise DbcError(f"{where}: {name} must travel alone in its message, "
                           f"{message.name} also carries {', '.join(n for n in message.signal_names if n != name)}")
