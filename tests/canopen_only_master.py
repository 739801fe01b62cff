"""A CANopen master that knows nothing but CiA 301, CiA 408, CiA 406 and two EDS files.

It imports nothing from hydrahil: ``canopen`` for the master side (SDO client, NMT,
PDO maps, EMCY consumer), python-can for the bus, the standard library for the rest.
Given the bus, the valve's node ID and EDS and the encoder's, it drives a CiA 408
proportional valve and reads its CiA 406 position encoder the way a PLC would:

1. heartbeat of its own (``0x700 + --master-id``), then waits for both boot-ups
   (a reset node brings them if they came earlier);
2. SDO: device type 0x1000, identity 0x1018, device name 0x1008 (segmented upload);
3. heartbeat producer 0x1017 on both nodes, heartbeat consumer 0x1016 on the valve;
4. PDOs: reads every mapping, then maps RPDO1 = control word 0x6040 + spool setpoint
   0x6300, TPDO1 = status word 0x6041 + spool actual 0x6301 (+ port pressures) on every
   SYNC, TPDO2 = spool actual by event timer, and the encoder's TPDO1 on every SYNC;
5. NMT start, then every ``--sync-ms``: RPDO1, then SYNC;
6. the CiA 408 control word DISABLED -> HOLD -> ACTIVE, each state read back from the
   status word (RMHD bits); HOLD holds the hold setpoint 0x6314, ACTIVE follows 0x6300;
   the encoder's 0x6004 shows the piston moving;
7. stops sending RPDOs: the command timeout must raise an EMCY and a fault state that
   closes the spool (error register 0x1001, history 0x1003); ACTIVE commanded without a
   fault reset must be refused (the state stays a fault state); a rising reset bit leaves
   the fault (EMCY error reset);
8. stops its own heartbeat in ACTIVE: the valve's consumer must raise EMCY 0x8130 and a
   fault state; an RPDO shorter than its mapping must raise EMCY 0x8210 and be ignored;
9. NMT stop (no PDO, no SDO) and pre-operational (no PDO, SDO);
10. bad SDO requests: no object, no subindex, read-only write, wrong length, unknown
    command specifier, wrong toggle bit, values beyond the EDS's limits, a non-zero
    write to 0x1003 sub 0, PDO rules (COB-ID of a valid PDO, an unmappable object, more
    than 64 bits), truncated frames: abort codes, and the node still answers; a
    segmented download;
11. 0x1017 = 0 (no heartbeat), reset communication (communication objects back to their
    defaults, application objects kept) and reset node (everything back to defaults),
    each with a boot-up.

At the end it prints one JSON object (``failed`` lists the checks that did not hold)
and exits 0 when all held, 1 otherwise; a bus that does not open gives one ``error:``
line and exit code 2.
"""
from __future__ import annotations

import argparse
import itertools
import json
import logging
import os
import statistics
import struct
import sys
import threading
import time

import can
import canopen
from canopen.nmt import NmtError
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

#: CiA 408 status word bits 0-3 (R M H D) -> device state.
STATES = {0b1000: "INIT", 0b1001: "DISABLED", 0b1011: "HOLD", 0b1111: "ACTIVE",
          0b0111: "FAULT_REACTION", 0b0011: "FAULT_HOLD", 0b0001: "FAULT_DISABLED",
          0b0000: "NOT_READY/FAULT_INIT"}
#: CiA 408 control word bits 0-3 (R M H D) for each target state.
DISABLED, HOLD, ACTIVE, RESET_FAULT = 0b0001, 0b0011, 0b0111, 0b1000
READY = 0b1000  # status word bit 3: no fault
HEARTBEAT_STATES = {0: "INITIALISING", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}
#: CiA 301 abort codes that answer a write of the wrong length.
WRONG_LENGTH = (0x06070010, 0x06070012, 0x06070013)
#: CiA 301 EMCY codes: heartbeat consumer timeout, PDO not processed (length error).
HEARTBEAT_LOST, PDO_LENGTH = 0x8130, 0x8210

DEVICE_TYPE, ERROR_REGISTER, ERROR_HISTORY, DEVICE_NAME, IDENTITY = 0x1000, 0x1001, 0x1003, 0x1008, 0x1018
CONSUMER_HEARTBEAT, PRODUCER_HEARTBEAT = 0x1016, 0x1017
CONTROL_WORD, STATUS_WORD, DEVICE_MODE, CONTROL_MODE = 0x6040, 0x6041, 0x6042, 0x6043
SPOOL_SETPOINT, SPOOL_ACTUAL, SPOOL_HOLD_SETPOINT = 0x6300, 0x6301, 0x6314
PORT_PRESSURES = (0x2101, 0x2102)
POSITION_VALUE = 0x6004
#: COB-ID bit 31 of a PDO: not valid.
PDO_INVALID = 1 << 31
#: Band around a spool target that counts as reached: 1 % of the rated opening [16384 = 100 %].
SPOOL_BAND = 164


def state_name(status_word: int | None) -> str | None:
    """The CiA 408 device state a status word shows (None for no status word)."""
    return None if status_word is None else STATES.get(status_word & 0x0F, f"0x{status_word & 0x0F:X}")


def interval_stats(stamps: list[float]) -> dict:
    """Count, median, minimum and maximum [ms] of the spacings of ``stamps`` [s]."""
    gaps = [1e3 * (b - a) for a, b in itertools.pairwise(stamps)]
    if not gaps:
        return {"n": 0, "median_ms": None, "min_ms": None, "max_ms": None}
    return {"n": len(gaps), "median_ms": round(statistics.median(gaps), 3),
            "min_ms": round(min(gaps), 3), "max_ms": round(max(gaps), 3)}


class Watch:
    """What the master hears from one node: boot-ups, heartbeats, EMCYs (monotonic times [s])."""

    def __init__(self, network: canopen.Network, node: canopen.RemoteNode):
        self.node = node
        self.bootups: list[float] = []
        self.heartbeats: list[tuple[float, int]] = []
        self.emcys: list[tuple[float, int, int]] = []
        self.changed = threading.Condition()
        network.subscribe(0x700 + node.id, self._on_heartbeat)
        node.emcy.add_callback(self._on_emcy)

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) != 1:
            return
        now, state = time.monotonic(), data[0] & 0x7F
        with self.changed:
            if state == 0:
                self.bootups.append(now)
            else:
                self.heartbeats.append((now, state))
            self.changed.notify_all()

    def _on_emcy(self, entry) -> None:
        with self.changed:
            self.emcys.append((time.monotonic(), entry.code, entry.register))
            self.changed.notify_all()

    def wait(self, condition, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] until ``condition()`` holds; whether it does."""
        with self.changed:
            return bool(self.changed.wait_for(condition, timeout))

    def heartbeat_state(self, since: float) -> str | None:
        """The NMT state of the last heartbeat heard after ``since`` (None: none)."""
        later = [s for t, s in self.heartbeats if t > since]
        return HEARTBEAT_STATES.get(later[-1], str(later[-1])) if later else None


class TpdoLog:
    """Counts and newest values of one TPDO map, decoded by the master's own EDS."""

    def __init__(self, pdo_map):
        self.map = pdo_map
        self.count = 0
        self.stamps: list[float] = []
        self.values: dict[int, int] = {}
        pdo_map.add_callback(self._on_pdo)

    def _on_pdo(self, pdo_map) -> None:
        self.count += 1
        self.stamps.append(time.monotonic())
        for var in pdo_map.map:
            if var.length:
                self.values[var.index] = var.raw


class Master:
    """The CANopen master: one ``canopen.Network``, the valve and its encoder as ``RemoteNode``."""

    def __init__(self, args: argparse.Namespace, network: canopen.Network, valve_od: canopen.ObjectDictionary,
                 encoder_od: canopen.ObjectDictionary):
        self.args = args
        self.network = network
        self.valve = network.add_node(args.node_id, valve_od)
        self.encoder = network.add_node(args.encoder_node_id, encoder_od)
        for node in (self.valve, self.encoder):
            node.sdo.RESPONSE_TIMEOUT = args.sdo_timeout
        self.watch = {node.id: Watch(network, node) for node in (self.valve, self.encoder)}
        self.summary: dict = {"node_id": args.node_id, "encoder_node_id": args.encoder_node_id}
        self.failed: list[str] = []
        self.errors: list[str] = []
        self.period = args.sync_ms * 1e-3
        self.patience = args.patience
        self.syncs = 0
        self.rpdos = 0
        self.control_word = 0
        self.setpoint = 0
        self.tpdo1 = self.tpdo2 = self.encoder_tpdo = None
        self.heartbeat = None

    # --- bookkeeping -------------------------------------------------------------------
    def check(self, name: str, holds: bool) -> bool:
        """Record check ``name``; whether it held."""
        if not holds:
            self.failed.append(name)
        return holds

    def phase(self, name: str, step) -> None:
        """Run ``step()`` and keep what it returns under ``name``; an exception fails the phase."""
        try:
            self.summary[name] = step()
        except (SdoAbortedError, SdoCommunicationError, NmtError, can.CanError, KeyError, ValueError,
                struct.error) as exc:
            self.errors.append(f"{name}: {type(exc).__name__}: {exc}")
            self.failed.append(name)

    def abort_code(self, action) -> int | None:
        """The SDO abort code ``action()`` gets (None: no abort)."""
        try:
            action()
        except SdoAbortedError as exc:
            return exc.code
        return None

    # --- the cycle: RPDO then SYNC every period --------------------------------------------
    def cycles(self, seconds: float, until=None, rpdo: bool = True) -> float | None:
        """Run the master's cycle for up to ``seconds``; the time [s] ``until()`` first held.

        Every period it sends RPDO1 (control word, spool setpoint; unless ``rpdo`` is
        False), then SYNC, on absolute deadlines.
        """
        rpdo1 = self.valve.rpdo[1]
        t0 = time.monotonic()
        deadline = t0
        while time.monotonic() - t0 < seconds:
            if rpdo:
                rpdo1[CONTROL_WORD].raw = self.control_word
                rpdo1[SPOOL_SETPOINT].raw = self.setpoint
                rpdo1.transmit()
                self.rpdos += 1
            self.network.sync.transmit()
            self.syncs += 1
            if until is not None and until():
                return time.monotonic() - t0
            deadline += self.period
            time.sleep(max(0.0, deadline - time.monotonic()))
        return None

    def status(self) -> int | None:
        """The last status word 0x6041 received by TPDO1 (None: none yet)."""
        return self.tpdo1.values.get(STATUS_WORD)

    def spool(self) -> int | None:
        """The last spool actual value 0x6301 received by TPDO1 [16384 = 100 %]."""
        return self.tpdo1.values.get(SPOOL_ACTUAL)

    def walk(self, control_word: int, state: str) -> dict:
        """Send ``control_word`` until the status word shows ``state``; what was seen."""
        self.control_word = control_word
        seen_before = self.tpdo1.count
        took = self.cycles(self.patience, until=lambda: self.tpdo1.count > seen_before
                           and state_name(self.status()) == state)
        sw = self.status()
        self.check(f"state {state}", took is not None)
        return {"control_word": control_word, "status_word": sw, "state": state_name(sw),
                "after_s": None if took is None else round(took, 3)}

    def settle_spool(self, target: int, seconds: float, rpdo: bool = True) -> int | None:
        """Cycles until the spool actual value is within 1 % of ``target``; the last one seen."""
        self.cycles(seconds, rpdo=rpdo,
                    until=lambda: self.spool() is not None and abs(self.spool() - target) <= SPOOL_BAND)
        return self.spool()

    # --- the phases -------------------------------------------------------------------
    def boot(self) -> dict:
        """Both boot-ups (a reset node brings them where they came before the master)."""
        found = {}
        for node in (self.valve, self.encoder):
            watch = self.watch[node.id]
            found[node.id] = watch.wait(lambda w=watch: w.bootups, self.args.boot_timeout)
        reset = not all(found.values())
        if reset:
            for node in (self.valve, self.encoder):
                node.nmt.send_command(0x81)
            for node in (self.valve, self.encoder):
                watch = self.watch[node.id]
                found[node.id] = watch.wait(lambda w=watch: w.bootups, self.patience)
        self.check("boot-up valve", found[self.valve.id])
        self.check("boot-up encoder", found[self.encoder.id])
        return {"valve": found[self.valve.id], "encoder": found[self.encoder.id], "after_reset_node": reset}

    def identity(self) -> dict:
        """Device type, device name (segmented upload) and identity of both nodes."""
        out = {}
        for label, node, profile in (("valve", self.valve, 408), ("encoder", self.encoder, 406)):
            device_type = node.sdo[DEVICE_TYPE].raw
            raw_name = node.sdo.upload(DEVICE_NAME, 0)
            identity = {name: node.sdo.upload(IDENTITY, sub) for sub, name in
                        ((1, "vendor_id"), (2, "product_code"), (3, "revision"), (4, "serial"))}
            out[label] = {"device_type": device_type, "profile": device_type & 0xFFFF,
                          "device_name": raw_name.decode("ascii", "replace"), "device_name_bytes": len(raw_name),
                          **{k: int.from_bytes(v, "little") for k, v in identity.items()}}
            self.check(f"{label} device type {profile}", device_type & 0xFFFF == profile)
            self.check(f"{label} device name segmented", len(raw_name) > 4)
        return out

    def heartbeat_config(self) -> dict:
        """Heartbeat producer on both nodes, the valve consuming this master's heartbeat."""
        ms = self.args.heartbeat_ms
        consumer = (self.args.master_id << 16) | self.args.consumer_ms
        for node in (self.valve, self.encoder):
            node.sdo[PRODUCER_HEARTBEAT].raw = ms
        self.valve.sdo[CONSUMER_HEARTBEAT][1].raw = consumer
        out = {"producer_ms": ms, "valve_readback": self.valve.sdo[PRODUCER_HEARTBEAT].raw,
               "encoder_readback": self.encoder.sdo[PRODUCER_HEARTBEAT].raw,
               "consumer": self.valve.sdo[CONSUMER_HEARTBEAT][1].raw}
        self.check("heartbeat producer written", out["valve_readback"] == out["encoder_readback"] == ms)
        self.check("heartbeat consumer written", out["consumer"] == consumer)
        return out

    def pdo_config(self) -> dict:
        """Read every mapping as the nodes have it, then map what this master uses."""
        self.valve.tpdo.read()
        self.valve.rpdo.read()
        self.encoder.tpdo.read()
        as_found = {f"{label}_{kind}{n}": {"cob_id": m.cob_id, "enabled": m.enabled, "trans_type": m.trans_type,
                                           "event_timer": m.event_timer,
                                           "map": [[v.index, v.subindex, v.length] for v in m.map]}
                    for label, node in (("valve", self.valve), ("encoder", self.encoder))
                    for kind, maps in (("tpdo", node.tpdo), ("rpdo", node.rpdo)) for n, m in maps.map.items()
                    if m.enabled}
        od = self.valve.object_dictionary
        rpdo1 = self.valve.rpdo[1]
        rpdo1.clear()
        rpdo1.add_variable(CONTROL_WORD)
        rpdo1.add_variable(SPOOL_SETPOINT)
        rpdo1.trans_type = 255
        rpdo1.enabled = True
        rpdo1.save()
        # The master's own RPDO must not be read back from an echoing bus (udp_multicast).
        self.network.unsubscribe(rpdo1.cob_id, rpdo1.on_message)
        tpdo1 = self.valve.tpdo[1]
        tpdo1.clear()
        for index in (STATUS_WORD, SPOOL_ACTUAL, *(i for i in PORT_PRESSURES if i in od)):
            tpdo1.add_variable(index)
        tpdo1.trans_type = 1
        tpdo1.enabled = True
        tpdo1.save()
        self.tpdo1 = TpdoLog(tpdo1)
        mapped = {"valve_rpdo1": [[v.index, v.subindex, v.length] for v in rpdo1.map],
                  "valve_tpdo1": [[v.index, v.subindex, v.length] for v in tpdo1.map]}
        if 2 in self.valve.tpdo.map:
            tpdo2 = self.valve.tpdo[2]
            tpdo2.clear()
            tpdo2.add_variable(SPOOL_ACTUAL)
            tpdo2.trans_type = 255
            tpdo2.event_timer = self.args.event_timer_ms
            tpdo2.enabled = True
            tpdo2.save()
            self.tpdo2 = TpdoLog(tpdo2)
            mapped["valve_tpdo2"] = {"event_timer_ms": self.args.event_timer_ms,
                                     "map": [[v.index, v.subindex, v.length] for v in tpdo2.map]}
        self.check("valve has a TPDO2 for the event timer", self.tpdo2 is not None)
        enc1 = self.encoder.tpdo[1]
        self.check("encoder TPDO1 maps 0x6004", any(v.index == POSITION_VALUE for v in enc1.map))
        enc1.trans_type = 1
        enc1.enabled = True
        enc1.save()
        self.encoder_tpdo = TpdoLog(enc1)
        mapped["encoder_tpdo1"] = [[v.index, v.subindex, v.length] for v in enc1.map]
        # Device and control mode: setpoint via bus, spool position open loop.
        self.valve.sdo[DEVICE_MODE].raw = 1
        self.valve.sdo[CONTROL_MODE].raw = 1
        self.valve.sdo[SPOOL_HOLD_SETPOINT].raw = self.args.hold_setpoint
        written = {}
        for index, sub, value in self.args.set:
            entry = self.valve.sdo[index]
            entry = entry[sub] if sub else entry
            entry.raw = value
            written[f"0x{index:04X}:{sub}"] = entry.raw
        return {"as_found": as_found, "mapped": mapped, "written": written,
                "device_mode": self.valve.sdo[DEVICE_MODE].raw, "control_mode": self.valve.sdo[CONTROL_MODE].raw,
                "hold_setpoint": self.valve.sdo[SPOOL_HOLD_SETPOINT].raw}

    def start(self) -> dict:
        """NMT start of both nodes, seen in their heartbeats; the first TPDO1."""
        t = time.monotonic()
        self.initial_status = self.valve.sdo[STATUS_WORD].raw
        for node in (self.valve, self.encoder):
            node.nmt.state = "OPERATIONAL"
        valve_w, enc_w = self.watch[self.valve.id], self.watch[self.encoder.id]
        self.cycles(self.patience, until=lambda: valve_w.heartbeat_state(t) == "OPERATIONAL"
                    and enc_w.heartbeat_state(t) == "OPERATIONAL" and self.tpdo1.count > 0)
        out = {"valve": valve_w.heartbeat_state(t), "encoder": enc_w.heartbeat_state(t),
               "initial_status_word": self.initial_status, "initial_state": state_name(self.initial_status)}
        self.check("valve OPERATIONAL", out["valve"] == "OPERATIONAL")
        self.check("encoder OPERATIONAL", out["encoder"] == "OPERATIONAL")
        self.check("TPDO1 after NMT start", self.tpdo1.count > 0)
        return out

    def quiet(self) -> None:
        """No SYNC until the TPDOs answering the ones sent are all in (up to ``--patience``)."""
        end = time.monotonic() + self.patience
        counts = None
        while time.monotonic() < end and counts != (self.tpdo1.count, self.encoder_tpdo.count):
            counts = (self.tpdo1.count, self.encoder_tpdo.count)
            time.sleep(max(5 * self.period, 0.1))

    def sync_and_heartbeat(self) -> dict:
        """``--observe-s`` of cycles: TPDO1 per SYNC, TPDO2 by its timer, heartbeat spacing."""
        self.control_word = 0
        self.quiet()
        t0, syncs0, tpdo0 = time.monotonic(), self.syncs, self.tpdo1.count
        enc0 = self.encoder_tpdo.count
        self.cycles(self.args.observe_s)
        t1 = time.monotonic()
        self.quiet()
        syncs = self.syncs - syncs0
        beats = [t for t, s in self.watch[self.valve.id].heartbeats if t0 <= t <= t1]
        enc_beats = [t for t, s in self.watch[self.encoder.id].heartbeats if t0 <= t <= t1]
        event = [t for t in self.tpdo2.stamps if t0 <= t <= t1] if self.tpdo2 else []
        out = {"syncs": syncs, "tpdo1": self.tpdo1.count - tpdo0, "encoder_tpdo1": self.encoder_tpdo.count - enc0,
               "valve_heartbeat": interval_stats(beats), "encoder_heartbeat": interval_stats(enc_beats),
               "tpdo2_event": interval_stats(event)}
        # One TPDO per SYNC: the window starts and ends with every answer in.
        self.check("a TPDO1 per SYNC", 0.9 * syncs <= out["tpdo1"] <= syncs)
        self.check("an encoder TPDO1 per SYNC", 0.9 * syncs <= out["encoder_tpdo1"] <= syncs)
        timer = out["tpdo2_event"]["median_ms"]
        self.check("TPDO2 by its event timer", timer is not None
                   and abs(timer - self.args.event_timer_ms) <= self.args.period_band * self.args.event_timer_ms)
        return out

    def state_walk(self) -> dict:
        """DISABLED, HOLD (hold setpoint), ACTIVE (the setpoint), the piston moves."""
        out = {}
        self.setpoint = self.args.setpoint
        out["disabled"] = self.walk(DISABLED, "DISABLED")
        self.cycles(0.2)
        out["disabled"]["spool"] = self.spool()
        self.check("spool closed in DISABLED", self.spool() is not None and abs(self.spool()) <= SPOOL_BAND)
        out["hold"] = self.walk(HOLD, "HOLD")
        out["hold"]["spool"] = self.settle_spool(self.args.hold_setpoint, self.patience)
        self.check("spool at the hold setpoint in HOLD", self.spool() is not None
                   and abs(self.spool() - self.args.hold_setpoint) <= SPOOL_BAND)
        position0 = self.encoder.sdo.upload(POSITION_VALUE, 0)
        out["active"] = self.walk(ACTIVE, "ACTIVE")
        out["active"]["spool"] = self.settle_spool(self.args.setpoint, self.patience)
        self.check("spool follows 0x6300 in ACTIVE", self.spool() is not None
                   and abs(self.spool() - self.args.setpoint) <= SPOOL_BAND)
        self.cycles(self.args.move_s)
        out["active"]["spool_sdo"] = self.valve.sdo[SPOOL_ACTUAL].raw
        self.setpoint = 0
        self.settle_spool(0, self.patience)
        position1 = self.encoder.sdo.upload(POSITION_VALUE, 0)
        out["encoder"] = {"position_before": int.from_bytes(position0, "little"),
                          "position_after": int.from_bytes(position1, "little"),
                          "tpdo_position": self.encoder_tpdo.values.get(POSITION_VALUE)}
        moved = out["encoder"]["position_after"] - out["encoder"]["position_before"]
        out["encoder"]["moved"] = moved
        self.check("piston moved with the spool open", moved > 0 if self.args.setpoint > 0 else moved < 0)
        return out

    def command_timeout(self) -> dict:
        """No more RPDOs: an EMCY, a fault state, the spool closed; ACTIVE refused until reset."""
        watch = self.watch[self.valve.id]
        emcys0 = len(watch.emcys)
        self.setpoint = self.args.setpoint
        self.cycles(0.1)                     # open again, then silence
        t_last = time.monotonic()
        took = self.cycles(self.patience, rpdo=False, until=lambda: len(watch.emcys) > emcys0)
        out = {"emcy_after_s": None if took is None else round(time.monotonic() - t_last, 3)}
        self.check("EMCY on command timeout", took is not None)
        if took is not None:
            _, code, register = watch.emcys[emcys0]
            out.update(code=code, register=register)
            self.check("EMCY code is an error", code & 0xFF00 != 0)
        self.cycles(self.patience, rpdo=False,
                    until=lambda: self.status() is not None and not self.status() & READY
                    and state_name(self.status()) != "FAULT_REACTION")
        out["fault_state"] = state_name(self.status())
        self.check("fault state after the EMCY", self.status() is not None and not self.status() & READY)
        out["error_register"] = self.valve.sdo[ERROR_REGISTER].raw
        out["error_history"] = [self.valve.sdo[ERROR_HISTORY][k].raw
                                for k in range(1, self.valve.sdo[ERROR_HISTORY][0].raw + 1)]
        self.check("error register set", out["error_register"] & 0x01 == 1)
        self.check("error history holds the EMCY", bool(out["error_history"])
                   and out["error_history"][0] & 0xFFFF == out.get("code"))
        out["fault_spool"] = self.settle_spool(0, self.patience, rpdo=False)
        self.check("spool closed in the fault state", self.spool() is not None and abs(self.spool()) <= SPOOL_BAND)
        # A forbidden transition: ACTIVE commanded from a fault state without a fault reset.
        before = self.status()
        out["forbidden"] = {"from": state_name(before), "control_word": ACTIVE,
                            "sdo_abort": self.abort_code(
                                lambda: self.valve.sdo.download(CONTROL_WORD, 0, struct.pack("<H", ACTIVE)))}
        self.cycles(0.3, rpdo=False)
        after = self.valve.sdo[STATUS_WORD].raw
        out["forbidden"]["to"] = state_name(after)
        self.check("ACTIVE refused in a fault state", not after & READY and state_name(after) != "ACTIVE")
        # Fault reset: R rising (0 -> 1) with DISABLED requested, over RPDO1 again.
        self.control_word, self.setpoint = DISABLED, 0
        self.cycles(0.1)
        emcys1 = len(watch.emcys)
        out["reset"] = self.walk(DISABLED | RESET_FAULT, "DISABLED")
        self.cycles(0.1, until=lambda: any(c & 0xFF00 == 0 for _, c, _ in watch.emcys[emcys1:]))
        out["reset"]["error_reset_emcy"] = any(c & 0xFF00 == 0 for _, c, _ in watch.emcys[emcys1:])
        self.check("EMCY error reset after the fault reset", out["reset"]["error_reset_emcy"])
        out["reset"]["error_register"] = self.valve.sdo[ERROR_REGISTER].raw
        self.check("error register clear after the reset", out["reset"]["error_register"] == 0)
        self.control_word = DISABLED
        self.cycles(0.1)
        return out

    def supervision(self) -> dict:
        """The valve's heartbeat consumer (this master's heartbeat stops in ACTIVE) and its
        check of an RPDO shorter than its mapping."""
        watch = self.watch[self.valve.id]
        self.setpoint = 0
        self.walk(ACTIVE, "ACTIVE")
        emcys0, consumer_s = len(watch.emcys), self.args.consumer_ms * 1e-3
        self.heartbeat.stop()
        t_stop = time.monotonic()
        took = self.cycles(consumer_s + self.patience,
                           until=lambda: any(c == HEARTBEAT_LOST for _, c, _ in watch.emcys[emcys0:]))
        lost = {"emcy_after_s": None if took is None else round(time.monotonic() - t_stop, 3)}
        self.check("EMCY on the lost master heartbeat", took is not None)
        self.cycles(self.patience, until=lambda: self.status() is not None and not self.status() & READY
                    and state_name(self.status()) != "FAULT_REACTION")
        lost["state"] = state_name(self.status())
        self.check("fault state on the lost master heartbeat", self.status() is not None and not self.status() & READY)
        self.heartbeat = self.start_heartbeat()
        self.control_word = DISABLED
        self.cycles(0.1)
        lost["reset"] = self.walk(DISABLED | RESET_FAULT, "DISABLED")["state"]
        self.control_word = DISABLED
        self.cycles(0.1)
        # An RPDO shorter than its mapping: not applied, EMCY 0x8210.
        emcys1 = len(watch.emcys)
        before = self.status()
        self.network.send_message(self.valve.rpdo[1].cob_id, bytes([ACTIVE, 0]))
        took = self.cycles(self.patience, until=lambda: any(c == PDO_LENGTH for _, c, _ in watch.emcys[emcys1:]))
        short = {"emcy": took is not None, "state_before": state_name(before), "state_after": state_name(self.status())}
        self.check("EMCY on a short RPDO", took is not None)
        self.check("a short RPDO is not applied", short["state_after"] == short["state_before"])
        return {"heartbeat_lost": lost, "short_rpdo": short}

    def nmt_states(self) -> dict:
        """STOPPED: no PDO, no SDO; PRE-OPERATIONAL: no PDO, SDO answered."""
        out = {}
        for name in ("STOPPED", "PRE-OPERATIONAL"):
            t = time.monotonic()
            self.valve.nmt.state = name
            watch = self.watch[self.valve.id]
            self.cycles(self.patience, until=lambda watch=watch, t=t, name=name: watch.heartbeat_state(t) == name)
            time.sleep(2 * self.period)
            count = self.tpdo1.count
            self.cycles(0.3)
            try:
                _ = self.valve.sdo[DEVICE_TYPE].raw   # an SDO upload: answered or not
                sdo = "answered"
            except SdoCommunicationError:
                sdo = "no answer"
            out[name] = {"heartbeat": watch.heartbeat_state(t), "tpdo1_during_syncs": self.tpdo1.count - count,
                         "sdo": sdo}
            self.check(f"heartbeat {name}", out[name]["heartbeat"] == name)
            self.check(f"no TPDO in {name}", out[name]["tpdo1_during_syncs"] == 0)
            self.check(f"SDO in {name}", sdo == ("no answer" if name == "STOPPED" else "answered"))
        return out

    def bad_sdo(self) -> dict:
        """Requests a server must abort, and truncated frames it must survive."""
        sdo = self.valve.sdo
        u32 = struct.pack("<L", 0x12345678)
        codes = {
            "no_object": self.abort_code(lambda: sdo.upload(0x5FFF, 0)),
            "no_subindex": self.abort_code(lambda: sdo.upload(IDENTITY, 0x55)),
            "read_only": self.abort_code(lambda: sdo.download(DEVICE_TYPE, 0, u32)),
            "wrong_length": self.abort_code(lambda: sdo.download(PRODUCER_HEARTBEAT, 0, u32)),
            "unknown_command": self.abort_code(lambda: sdo.request_response(bytes([0xE0, 0, 0x10, 0, 0, 0, 0, 0]))),
        }
        # A segment request with the wrong toggle bit in a segmented upload (0x1008).
        sdo.request_response(bytes([0x40, *struct.pack("<HB", DEVICE_NAME, 0), 0, 0, 0, 0]))
        codes["toggle_bit"] = self.abort_code(lambda: sdo.request_response(bytes([0x70, 0, 0, 0, 0, 0, 0, 0])))
        codes["value_too_high"] = self.abort_code(lambda: sdo.download(CONTROL_MODE, 0, bytes([5])))
        codes["value_too_low"] = self.abort_code(lambda: sdo.download(DEVICE_MODE, 0, bytes([0])))
        # The error history: cleared by writing 0 to its sub-index 0, any other value refused.
        codes["history_nonzero"] = self.abort_code(lambda: sdo.download(ERROR_HISTORY, 0, bytes([1])))
        sdo.download(ERROR_HISTORY, 0, bytes([0]))
        history_after_clear = sdo[ERROR_HISTORY][0].raw
        # PDO rules (TPDO3, disabled as shipped): a COB-ID change of a valid PDO, a mapping of
        # an object that cannot be mapped, a mapping beyond 64 bits.
        com, mapping = 0x1802, 0x1A02
        cob = sdo[com][1].raw
        sdo[com][1].raw = cob & ~PDO_INVALID                       # valid as it is
        codes["valid_cob_id_change"] = self.abort_code(lambda: sdo.download(com, 1, struct.pack("<L", cob + 1 & 0x7FF)))
        sdo[com][1].raw = cob | PDO_INVALID
        sdo[mapping][0].raw = 0
        codes["not_mappable"] = self.abort_code(lambda: sdo.download(mapping, 1, struct.pack("<L", 0x10000020)))
        for sub in range(1, 6):
            sdo[mapping][sub].raw = 0x63010010                     # 5 x 16 bits
        codes["pdo_too_long"] = self.abort_code(lambda: sdo.download(mapping, 0, bytes([5])))
        # A segmented download of a 2-byte object.
        sdo.download(SPOOL_HOLD_SETPOINT, 0, struct.pack("<h", -500), force_segment=True)
        segmented = sdo[SPOOL_HOLD_SETPOINT].raw
        sdo[SPOOL_HOLD_SETPOINT].raw = self.args.hold_setpoint
        truncated = {}
        for label, frame in (("empty", b""), ("two_bytes", bytes([0x40, 0x00]))):
            try:
                sdo.request_response(frame)
                truncated[label] = "answered"
            except SdoAbortedError as exc:
                truncated[label] = f"abort 0x{exc.code:08X}"
            except SdoCommunicationError:
                truncated[label] = "no answer"
        still = sdo[DEVICE_TYPE].raw
        self.check("abort: object does not exist", codes["no_object"] == 0x06020000)
        self.check("abort: subindex does not exist", codes["no_subindex"] == 0x06090011)
        self.check("abort: read-only object", codes["read_only"] == 0x06010002)
        self.check("abort: wrong length", codes["wrong_length"] in WRONG_LENGTH)
        self.check("abort: unknown command specifier", codes["unknown_command"] == 0x05040001)
        self.check("answers after bad requests", still & 0xFFFF == 408)
        self.check("abort: toggle bit", codes["toggle_bit"] == 0x05030000)
        self.check("abort: value too high", codes["value_too_high"] == 0x06090031)
        self.check("abort: value too low", codes["value_too_low"] == 0x06090032)
        self.check("abort: error history written non-zero", codes["history_nonzero"] == 0x06090030)
        self.check("error history cleared", history_after_clear == 0)
        self.check("segmented download", segmented == -500)
        self.check("abort: COB-ID of a valid PDO", codes["valid_cob_id_change"] == 0x06090030)
        self.check("abort: object not mappable", codes["not_mappable"] == 0x06040041)
        self.check("abort: PDO length exceeded", codes["pdo_too_long"] == 0x06040042)
        return {"codes": {k: None if v is None else f"0x{v:08X}" for k, v in codes.items()},
                "truncated": truncated, "device_type_after": still, "history_after_clear": history_after_clear,
                "segmented_download": segmented}

    def resets(self) -> dict:
        """Reset communication keeps application objects; reset node restores every default."""
        od = self.valve.object_dictionary
        hb_default = od[PRODUCER_HEARTBEAT].default or 0
        hold_default = od[SPOOL_HOLD_SETPOINT].default or 0
        out = {"defaults": {"heartbeat_ms": hb_default, "hold_setpoint": hold_default}}
        watch = self.watch[self.valve.id]
        # 0x1017 = 0: no heartbeat at all.
        self.valve.sdo[PRODUCER_HEARTBEAT].raw = 0
        t0 = time.monotonic()
        time.sleep(4 * self.args.heartbeat_ms * 1e-3 + 2 * self.args.sdo_timeout)
        out["heartbeats_with_0x1017_0"] = sum(1 for t, _ in watch.heartbeats if t > t0 + self.args.heartbeat_ms * 1e-3)
        self.check("no heartbeat with 0x1017 = 0", out["heartbeats_with_0x1017_0"] == 0)
        for label, command in (("reset_communication", 0x82), ("reset_node", 0x81)):
            booted = len(watch.bootups)
            self.valve.nmt.send_command(command)
            seen = watch.wait(lambda booted=booted: len(watch.bootups) > booted, self.patience)
            out[label] = {"boot_up": seen, "heartbeat_ms": self.valve.sdo[PRODUCER_HEARTBEAT].raw,
                          "hold_setpoint": self.valve.sdo[SPOOL_HOLD_SETPOINT].raw,
                          "status_word": self.valve.sdo[STATUS_WORD].raw,
                          "tpdo2": [self.valve.sdo[0x1801][1].raw, self.valve.sdo[0x1801][5].raw,
                                    self.valve.sdo[0x1A01][0].raw]}
            self.check(f"TPDO2 as shipped after {label}", out[label]["tpdo2"] == [
                od[0x1801][1].default, od[0x1801][5].default, od[0x1A01][0].default])
            self.check(f"boot-up after {label}", seen)
            self.check(f"heartbeat default after {label}", out[label]["heartbeat_ms"] == hb_default)
        self.check("reset communication keeps the hold setpoint",
                   out["reset_communication"]["hold_setpoint"] == self.args.hold_setpoint)
        self.check("reset node restores the hold setpoint", out["reset_node"]["hold_setpoint"] == hold_default)
        self.check("reset node: the device state is INIT", state_name(out["reset_node"]["status_word"]) == "INIT")
        return out

    def start_heartbeat(self):
        """This master's heartbeat (OPERATIONAL) every ``--heartbeat-ms``; the periodic task."""
        return self.network.send_periodic(0x700 + self.args.master_id, [0x05], self.args.heartbeat_ms * 1e-3)

    def run(self, on_ready=None) -> dict:
        self.heartbeat = self.start_heartbeat()
        try:
            if on_ready is not None:
                on_ready()
            self.phase("boot_up", self.boot)
            self.phase("identity", self.identity)
            self.phase("heartbeat_config", self.heartbeat_config)
            self.phase("pdo", self.pdo_config)
            if self.tpdo1 is not None:
                self.phase("nmt_start", self.start)
                self.phase("sync", self.sync_and_heartbeat)
                self.phase("states", self.state_walk)
                self.phase("command_timeout", self.command_timeout)
                self.phase("supervision", self.supervision)
                self.phase("nmt", self.nmt_states)
            self.phase("bad_sdo", self.bad_sdo)
            self.phase("resets", self.resets)
        finally:
            self.heartbeat.stop()
        hb = self.summary.get("sync", {}).get("valve_heartbeat", {})
        if hb.get("median_ms") is not None:
            self.check("heartbeat period",
                       abs(hb["median_ms"] - self.args.heartbeat_ms) <= self.args.period_band * self.args.heartbeat_ms)
        self.summary["emcys"] = [{"t": round(t, 3), "code": f"0x{c:04X}", "register": r}
                                 for t, c, r in self.watch[self.valve.id].emcys]
        self.summary["syncs_sent"], self.summary["rpdos_sent"] = self.syncs, self.rpdos
        self.summary["failed"], self.summary["errors"] = self.failed, self.errors
        return self.summary


def object_write(text: str) -> tuple[int, int, int]:
    """``INDEX[:SUB]=VALUE`` (numbers in any base Python reads) as (index, subindex, value)."""
    try:
        where, value = text.split("=")
        index, _, sub = where.partition(":")
        return int(index, 0), int(sub or "0", 0), int(value, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not INDEX[:SUB]=VALUE: {text!r}") from None


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-i", "--interface", default="virtual", help="python-can interface")
    p.add_argument("-c", "--channel", default="vcan0", help="python-can channel")
    p.add_argument("--node-id", type=int, default=16, help="the valve's node ID (default: 16)")
    p.add_argument("--encoder-node-id", type=int, help="the encoder's node ID (default: node ID + 1)")
    p.add_argument("--eds", required=True, help="the valve's EDS file")
    p.add_argument("--encoder-eds", required=True, help="the encoder's EDS file")
    p.add_argument("--master-id", type=int, default=1, help="node ID of this master's heartbeat (default: 1)")
    p.add_argument("--sync-ms", type=float, default=10.0, help="SYNC period [ms] (default: 10)")
    p.add_argument("--heartbeat-ms", type=int, default=50, help="heartbeat producer time [ms] (default: 50)")
    p.add_argument("--consumer-ms", type=int, default=1000, help="valve's heartbeat consumer time [ms] (default: 1000)")
    p.add_argument("--event-timer-ms", type=int, default=50, help="valve TPDO2 event timer [ms] (default: 50)")
    p.add_argument("--period-band", type=float, default=0.2,
                   help="relative band of the heartbeat and event-timer periods' medians (default: 0.2)")
    p.add_argument("--setpoint", type=int, default=1638,
                   help="spool setpoint in ACTIVE [16384 = 100 %%] (default: 10 %%)")
    p.add_argument("--hold-setpoint", type=int, default=328,
                   help="spool hold setpoint [16384 = 100 %%] (default: 2 %%)")
    p.add_argument("--move-s", type=float, default=0.3, help="time the spool stays open in ACTIVE [s]")
    p.add_argument("--observe-s", type=float, default=1.0, help="time the SYNC and heartbeat are watched [s]")
    p.add_argument("--set", action="append", default=[], type=object_write, metavar="INDEX[:SUB]=VALUE",
                   help="an SDO write to the valve before the start, e.g. a manufacturer object of its EDS")
    p.add_argument("--boot-timeout", type=float, default=60.0, help="wait for the boot-ups [s]")
    p.add_argument("--patience", type=float, default=5.0, help="longest wait for any one answer or state [s]")
    p.add_argument("--sdo-timeout", type=float, default=1.0, help="SDO response timeout [s]")
    return p


def main(argv=None, on_ready=None) -> int:
    """Run the master; ``on_ready()`` is called once it listens (before any boot-up is due)."""
    args = parser().parse_args(argv)
    if args.encoder_node_id is None:
        args.encoder_node_id = args.node_id + 1
    # The SDO client logs the timeouts this master provokes on purpose; the summary has them.
    logging.getLogger("canopen").setLevel(logging.CRITICAL)
    ods = []
    for path, node_id in ((args.eds, args.node_id), (args.encoder_eds, args.encoder_node_id)):
        try:
            if not os.path.isfile(path):
                raise OSError("no such file")
            ods.append(canopen.import_od(path, node_id))
        except (OSError, ValueError, KeyError) as exc:
            print(f"error: cannot read the EDS {path}: {exc}", file=sys.stderr)
            return 2
    network = canopen.Network()
    try:
        network.connect(interface=args.interface, channel=args.channel)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        print(f"error: cannot open {args.interface} {args.channel}: {exc}", file=sys.stderr)
        return 2
    try:
        summary = Master(args, network, *ods).run(on_ready)
    finally:
        network.disconnect()
    print(json.dumps(summary))
    return 0 if not summary["failed"] else 1


if __name__ == "__main__":
    sys.exit(main())
