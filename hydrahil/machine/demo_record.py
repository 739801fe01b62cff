"""What a machine run leaves to read: the bus as the controller hears it, decoded.

:class:`BusRecord` is a python-can listener (the lockstep driver's ``logger``, or the
logger of the controller's bus in real time): it keeps the pump's PUMPS (pressure, flow),
each section's AVnnMF flows, and the bits every frame takes on the wire in windows of
:data:`LOAD_WINDOW_S` (bus load over time).
"""
from __future__ import annotations

from collections.abc import Sequence

import can
import numpy as np

from hydrahil.bus.link import frame_bits
from hydrahil.devices import aux_valve as av
from hydrahil.machine.controller import PGN_PUMP_STATUS, decoded

LOAD_WINDOW_S = 0.1


class BusRecord(can.Listener):
    """Decoded pump and section readings and the bus load of a run.

    Parameters
    ----------
    names : sequence of str
        The machine's functions, section order.
    bitrate : float
        Bit rate the load is a share of [bit/s].
    """

    def __init__(self, names: Sequence[str], bitrate: float):
        self.names, self.bitrate = tuple(names), bitrate
        messages = av.matrix_messages()
        self.pump_layout = av.RawLayout(messages["PUMPS"])
        self.measured_layout = av.RawLayout(messages["AV00MF"])
        self.pump: list[tuple[float, float, float, float]] = []   # t, pressure [bar], flow [l/min], flow limited
        self.flows: dict[str, list[tuple[float, float]]] = {n: [] for n in self.names}   # t, flow [% of rated]
        self.bits: dict[int, int] = {}
        self.frames = 0
        self.t0: float | None = None

    def on_message_received(self, msg: can.Message) -> None:
        """One frame of the bus."""
        if self.t0 is None:
            self.t0 = msg.timestamp
        t = msg.timestamp - self.t0
        self.frames += 1
        window = int(t / LOAD_WINDOW_S)
        self.bits[window] = self.bits.get(window, 0) + frame_bits(msg)
        if not msg.is_extended_id:
            return
        pgn = (msg.arbitration_id >> 8) & 0x3FFFF
        if pgn == PGN_PUMP_STATUS:
            values = decoded(self.pump_layout, bytes(msg.data))
            self.pump.append((t, values["PumpPressure"], values["PumpFlow"], values["FlowLimited"]))
        elif av.PGN_MEASURED <= pgn < av.PGN_MEASURED + len(self.names):
            values = decoded(self.measured_layout, bytes(msg.data))
            self.flows[self.names[pgn - av.PGN_MEASURED]].append((t, values["ExtendPortMeasuredFlow"]))

    def load(self) -> tuple[np.ndarray, np.ndarray]:
        """Window start times [s] and bus load in each window [-]."""
        if not self.bits:
            return np.zeros(0), np.zeros(0)
        windows = np.arange(max(self.bits) + 1)
        bits = np.array([self.bits.get(int(w), 0) for w in windows], dtype=float)
        return windows * LOAD_WINDOW_S, bits / (self.bitrate * LOAD_WINDOW_S)
