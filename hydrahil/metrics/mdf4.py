"""MDF4 recordings (``--log run.mf4``): raw frames, decoded signals and the nodes' traces in one file.

An :class:`Mdf4Recorder` is a python-can listener. It keeps every frame as a packed
record (one ``bytes`` append per frame, nothing else in the tick), moves them in chunks
into asammdf's on-disk buffer, and when stopped (end of the run, a fault, Ctrl-C) writes
one ASAM MDF 4.10 file:

* ``CAN_DataFrame`` (and ``CAN_RemoteFrame``): the raw frames in the ASAM bus-logging
  layout (ID, IDE, DLC, DataLength, DataBytes, Dir, BusChannel, EDL, BRS, ESI), as
  asammdf's ``extract_bus_logging`` and python-can's MF4 reader read them;
* one channel group per DBC message seen: each signal decoded from the frames, in its
  DBC unit, on the frames' timestamps;
* one channel group per traced node: every trace column (:mod:`hydrahil.trace`) as
  ``<node>.<column>`` with its unit (the plant's true states in SI units).

All groups share one time axis: seconds since the header's start time.
asammdf is an optional extra (``pip install 'hydrahil[mdf4]'``), imported when a
recorder is made.
"""
from __future__ import annotations

import math
import struct
import sys
import time
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import can
import numpy as np

from hydrahil.errors import ConfigError
from hydrahil.trace import LabelledTrace

#: What a run without asammdf is told.
MISSING_ASAMMDF = "writing an .mf4 recording needs asammdf: pip install 'hydrahil[mdf4]'"

#: One frame as kept during the run: time [s], ID, IDE, Rx, EDL, BRS, ESI, remote, channel, DLC,
#: data length, 64 data bytes.
_RECORD = struct.Struct("<dI9B64s")
_RECORD_DTYPE = np.dtype([("t", "<f8"), ("id", "<u4"), ("ide", "u1"), ("rx", "u1"), ("edl", "u1"), ("brs", "u1"),
                          ("esi", "u1"), ("remote", "u1"), ("channel", "u1"), ("dlc", "u1"),
                          ("length", "u1"), ("data", "(64,)u1")])
assert _RECORD_DTYPE.itemsize == _RECORD.size
#: Frames kept before they move into asammdf's buffer (about 0.3 MiB).
CHUNK_FRAMES = 4096
#: Frame timestamps above this [s] are wall-clock times (after 2001), else a run's own clock.
_EPOCH_TIMES_S = 1e9

#: What each trace role holds, for the channel comments.
ROLE_TEXT = {"reference": "reference the controller followed", "measured": "signal as the controller received it",
             "command": "command as the controller sent it", "state": "true plant state",
             "input": "input the plant held from this tick on",
             "output": "true sensor signal before fault stages and quantisation (NaN while not sensed)"}


def is_mdf4(path: str | Path | None) -> bool:
    """Whether a ``--log`` path asks for an MDF4 recording (suffix ``.mf4``)."""
    return path is not None and Path(path).suffix.lower() == ".mf4"


def _asammdf() -> Any:
    try:
        import asammdf
    except ImportError:
        raise ConfigError(MISSING_ASAMMDF) from None
    return asammdf


def _bus_dtype(kind: str) -> np.dtype:
    """The ASAM bus-logging record of ``CAN_DataFrame`` or ``CAN_RemoteFrame``."""
    fields = [("BusChannel", "<u1"), ("ID", "<u4"), ("IDE", "<u1"), ("DLC", "<u1"), ("DataLength", "<u1")]
    if kind == "CAN_DataFrame":
        fields += [("DataBytes", "(64,)u1"), ("Dir", "<u1"), ("EDL", "<u1"), ("BRS", "<u1"), ("ESI", "<u1")]
    else:
        fields += [("Dir", "<u1")]
    return np.dtype([(f"{kind}.{name}", kind_) for name, kind_ in fields])


def _bus_records(frames: np.ndarray, kind: str) -> np.ndarray:
    """``frames`` (records of :data:`_RECORD_DTYPE`) in the bus-logging layout of ``kind``."""
    out = np.zeros(len(frames), dtype=_bus_dtype(kind))
    out[f"{kind}.BusChannel"] = frames["channel"]
    out[f"{kind}.ID"] = frames["id"]
    out[f"{kind}.IDE"] = frames["ide"]
    out[f"{kind}.DLC"] = frames["dlc"]
    out[f"{kind}.DataLength"] = frames["length"]
    out[f"{kind}.Dir"] = 1 - frames["rx"]   # ASAM: 0 Rx, 1 Tx
    if kind == "CAN_DataFrame":
        out[f"{kind}.DataBytes"] = frames["data"]
        out[f"{kind}.EDL"] = frames["edl"]
        out[f"{kind}.BRS"] = frames["brs"]
        out[f"{kind}.ESI"] = frames["esi"]
    return out


def trace_origin(node: Any) -> float | None:
    """Where time 0 of ``node``'s trace is on the node's clock [s]: a plant engine's start, a
    controller's reference start; None before it started."""
    engine = getattr(node, "engine", None)
    if engine is not None and getattr(engine, "trace", None) is node.trace:
        return float(engine.t0)
    origin = getattr(node, "t_ref0", None)
    return None if origin is None else float(origin)


def on_wall_clock(node: Any) -> bool:
    """Whether ``node`` ran on the wall clock (``time.perf_counter``, the real-time loop's)."""
    return getattr(node, "clock", None) is time.perf_counter


class Mdf4Recorder(can.Listener):
    """Records every frame and, when stopped, writes ``path`` as ASAM MDF 4.10.

    Parameters
    ----------
    path : str or Path
        The ``.mf4`` file; created now (a path that cannot be written is refused at once).
    codec : MatrixCodec, optional
        The run's CAN matrix: its messages' signals are decoded into channels.
    nodes : mapping of str to node, optional
        The run's nodes by name: the trace of each that keeps one is written beside the frames.
    """

    def __init__(self, path: str | Path, codec: Any = None, nodes: Mapping[str, Any] | None = None):
        self._asammdf = _asammdf()
        self.path = Path(path)
        try:
            self._file = self.path.open("wb")
        except OSError as exc:
            raise ConfigError(f"cannot record to {path}: {exc.strerror or exc}") from None
        self.codec = codec
        self.nodes = dict(nodes or {})
        self.start_time = datetime.now(UTC)
        self._wall_start_s = self.start_time.timestamp()
        #: Time [s] on the frames' time base that is 0 in the file; known from the first frame.
        self._base_s: float | None = None
        self._pending = bytearray()
        self._kept = 0
        self.frames = 0
        self._stopped = False
        self._mdf = self._asammdf.MDF(version="4.10")
        self._mdf.header.start_time = self.start_time
        self._groups: dict[str, int] = {}

    def on_message_received(self, msg: can.Message) -> None:
        """Keep ``msg`` (a data or remote frame; error frames are not recorded)."""
        if msg.is_error_frame:
            return
        channel = msg.channel if isinstance(msg.channel, int) and 0 <= msg.channel < 256 else 0
        data = bytes(msg.data)
        self._pending += _RECORD.pack(msg.timestamp, msg.arbitration_id, msg.is_extended_id, msg.is_rx, msg.is_fd,
                                      msg.bitrate_switch, msg.error_state_indicator, msg.is_remote_frame, channel,
                                      msg.dlc, len(data), data)
        self._kept += 1
        if self._kept >= CHUNK_FRAMES:
            self._flush()

    def _base(self, first_time_s: float) -> float:
        if self._base_s is None:
            self._base_s = self._wall_start_s if first_time_s > _EPOCH_TIMES_S else 0.0
        return self._base_s

    def _group(self, kind: str) -> int:
        """The index of the bus-logging group ``kind``, made on first use."""
        if kind not in self._groups:
            asammdf = self._asammdf
            from asammdf.blocks.v4_blocks import SourceInformation
            from asammdf.blocks.v4_constants import BUS_TYPE_CAN, SOURCE_BUS
            source = SourceInformation(source_type=SOURCE_BUS, bus_type=BUS_TYPE_CAN)
            index = self._mdf.append(asammdf.Signal(np.zeros(0, dtype=_bus_dtype(kind)), np.zeros(0), name=kind,
                                                    source=source),
                                     acq_name="CAN", comment=self._bus_comment(kind))
            self._groups[kind] = len(self._mdf.groups) - 1 if index is None else index
        return self._groups[kind]

    def _bus_comment(self, kind: str) -> str:
        what = "data frames" if kind == "CAN_DataFrame" else "remote frames"
        return (f"raw CAN {what} as logged during the run (ASAM bus logging; Dir 0 = received, 1 = sent "
                "by the logging node)")

    def _take(self) -> np.ndarray:
        frames = np.frombuffer(bytes(self._pending), dtype=_RECORD_DTYPE)
        self._pending.clear()
        self._kept = 0
        return frames

    def _flush(self) -> None:
        """Move the frames kept so far into asammdf's buffer."""
        frames = self._take()
        if not len(frames):
            return
        t = frames["t"] - self._base(float(frames["t"][0]))
        for kind, rows in (("CAN_DataFrame", frames["remote"] == 0), ("CAN_RemoteFrame", frames["remote"] == 1)):
            if rows.any():
                self._mdf.extend(self._group(kind), [(t[rows], None), (_bus_records(frames[rows], kind), None)])
        self.frames += len(frames)

    def stop(self) -> None:
        """Write the file: frames, decoded signals, traces; closed even when a part fails."""
        if self._stopped:
            return
        self._stopped = True
        try:
            self._flush()
            self._group("CAN_DataFrame")   # an empty run still has its bus group
            for part, write in (("decoded signals", self._write_signals), ("traces", self._write_traces)):
                try:
                    write()
                except Exception as exc:   # the frames are written all the same
                    print(f"warning: {self.path}: {part} not written: {exc}", file=sys.stderr)
            self._mdf.header.comment = self._file_comment()
            self._mdf.save(self._file, overwrite=True, compression=2)
        finally:
            self._mdf.close()
            self._file.close()

    def _file_comment(self) -> str:
        parts = ["hydrahil run: the raw CAN frames (group 'CAN', ASAM bus logging)"]
        if self.codec is not None:
            parts.append(f"the signals of {Path(self.codec.path).name} decoded from them (one group per message)")
        if self.nodes:
            parts.append("the traces of " + ", ".join(self.nodes) + " (true plant states in SI units)")
        return ", ".join(parts) + f"; time 0 = the header's start time; {self.frames} frames"

    def _write_signals(self) -> None:
        """One channel group per DBC message seen: its signals decoded, in their DBC units."""
        if self.codec is None or not self.frames:
            return
        frames = self._mdf.get("CAN_DataFrame", self._groups["CAN_DataFrame"], raw=True)   # from asammdf's buffer
        ids = frames.samples["CAN_DataFrame.ID"] & 0x1FFFFFFF
        extended = frames.samples["CAN_DataFrame.IDE"].astype(bool)
        lengths = frames.samples["CAN_DataFrame.DataLength"]
        data = frames.samples["CAN_DataFrame.DataBytes"]
        asammdf = self._asammdf
        for (frame_id, is_extended), message in self.codec.by_id.items():
            rows = np.flatnonzero((ids == frame_id) & (extended == is_extended) & (lengths == message.length))
            if not len(rows):
                continue
            decoded = [message.decode(data[i, :message.length].tobytes()) for i in rows]
            names = list(dict.fromkeys(name for values in decoded for name in values))  # all of a multiplexed one
            t = frames.timestamps[rows]
            signals = [asammdf.Signal(np.array([d.get(name, math.nan) for d in decoded], dtype=float), t, name=name,
                                      unit=message.message.get_signal_by_name(name).unit or "",
                                      comment=f"{message.name}.{name} decoded from the CAN_DataFrame group")
                       for name in names]
            self._mdf.append(signals, acq_name=message.name,
                             comment=f"message {message.name} (0x{frame_id:X}) of {Path(self.codec.path).name}: "
                                     "each signal decoded from the logged frames, in its DBC unit")

    def _write_traces(self) -> None:
        """One channel group per traced node: its trace columns ``<node>.<column>`` with their units."""
        asammdf = self._asammdf
        for name, node in self.nodes.items():
            trace = getattr(node, "trace", None)
            origin = trace_origin(node) if isinstance(trace, LabelledTrace) else None
            if trace is None or origin is None or not len(trace):
                continue
            if on_wall_clock(node):  # the node's clock is perf_counter, the frames' time.time()
                origin += time.time() - time.perf_counter()
            base = self._base(origin if math.isfinite(origin) else 0.0)
            rows = trace.to_numpy()
            t = rows[:, 0] + origin - base
            signals = [asammdf.Signal(rows[:, i].copy(), t, name=f"{name}.{column.name}", unit=column.unit,
                                      comment=f"{name}: {ROLE_TEXT.get(column.role, column.role)}")
                       for i, column in enumerate(trace.columns) if i > 0]
            if signals:
                self._mdf.append(signals, acq_name=name,
                                 comment=f"trace of node {name}, one row per tick: "
                                         + ", ".join(sorted({c.role for c in trace.columns[1:]})))
