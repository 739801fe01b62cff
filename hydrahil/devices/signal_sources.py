"""Signals the law needs from other nodes on the bus than the drive and its encoder.

A maker's drive carries no port pressures; on a real machine they come from transducers
of their own (CiA 404 measuring devices) or another node's TPDO. A :class:`SignalSource`
is one such node for hydrahil's CiA 402 master
(:class:`~hydrahil.devices.cia402_master.Drive402Master`, ``sources=``): the master adds
it to the nodes it configures (NMT, error control, identity), maps its TPDOs as the source
lays them out, waits for them in every complete set, and merges what :meth:`decode`
makes of them into the law's signals.
"""
from __future__ import annotations

from typing import Protocol

import canopen


class SignalSource(Protocol):
    """Another node giving drive signals by TPDO.

    Attributes
    ----------
    name : str
        Node name in the master's summaries (``"pressure_a"``).
    node_id : int
    od : canopen.ObjectDictionary
        The node's object dictionary (its EDS).
    profile : int
        The CiA profile its 0x1000 names (404), checked against the device by SDO.
    signals : tuple of str
        The drive signals it gives (``("PressureA",)``).
    tpdos : dict
        PDO number -> (objects ``(index, subindex)``, transmission type): mapped by SDO.
    """

    name: str
    node_id: int
    od: canopen.ObjectDictionary
    profile: int
    signals: tuple[str, ...]
    tpdos: dict[int, tuple[list[tuple[int, int]], int]]

    def configure(self, node: canopen.RemoteNode) -> None:
        """Settings by SDO before the PDOs are mapped (scaling, units); the node is pre-operational."""

    def decode(self, node: canopen.RemoteNode) -> dict[str, float]:
        """The signals [the drive's units] from the node's last TPDOs (``node.tpdo[n].map``)."""
