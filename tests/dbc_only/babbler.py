"""A third node that knows nothing but the DBC and babbles on the matrix's own IDs.

It imports nothing from hydrahil: python-can for the bus, cantools for the matrix.
Every ``1 / rate`` seconds it sends one frame on a matrix ID drawn at random, of the
message's DBC length and with random bytes (so about one frame in 256 passes a
profile-2 CRC-8 by chance, one in 65536 a profile-5 CRC-16), or, with ``--impostor``,
well-formed frames: the command message with a valid E2E CRC and counter (of its
profile) and a fixed command, under the
29-bit (extended) ID of the same number as the command's 11-bit one, or, with
``--replay S``, frames of the matrix it heard S seconds ago or earlier, sent again.

Use it as a lockstep node (:class:`Babbler`: ``period_s``, ``start``, ``on_frame``,
``on_tick``, ``stop``) or as a process on a real bus (``main``), which prints one JSON
line with the number of frames sent.
"""
from __future__ import annotations

import argparse
import bisect
import json
import random
import time

import can
import cantools
from dbc_e2e import e2e_signals, next_counter, protect, spin_until


class Babbler:
    """Random payloads on the matrix's IDs, or E2E-valid impostor commands.

    Parameters
    ----------
    db : cantools Database
    rate_hz : float
        Frames sent per second [1/s].
    seed : int
    impostor : str or None
        Name of a message to imitate under the 29-bit ID of its number (valid CRC and
        counter, every signal at ``impostor_value``) instead of babbling.
    replay_s : float or None
        Instead of babbling, send again frames of the matrix it heard, each from about
        ``replay_s`` [s] ago or older (valid CRC, stale counter).
    """

    def __init__(self, db, rate_hz: float, seed: int = 0, impostor: str | None = None,
                 impostor_value: float | None = None, replay_s: float | None = None):
        self.period_s = 1.0 / rate_hz
        self.messages = list(db.messages)
        self.rng = random.Random(seed)
        self.impostor = db.get_message_by_name(impostor) if impostor else None
        self.impostor_value = impostor_value
        self.counter = 0
        self.sent = 0
        self._send = None
        self.replay_s = replay_s
        self.heard: list[tuple[float, can.Message]] = []
        self._ids = {(m.frame_id, m.is_extended_frame) for m in self.messages}

    def start(self, now, send, clock=None):
        self._send = send

    def on_frame(self, msg, now):
        if self.replay_s is not None and (msg.arbitration_id, msg.is_extended_id) in self._ids:
            self.heard.append((now, msg))

    def stop(self, now):
        pass

    def frame(self) -> can.Message:
        """The next frame to send."""
        if self.impostor is not None:
            return self._impostor_frame()
        if self.replay_s is not None:
            return self._replayed_frame()
        message = self.rng.choice(self.messages)
        data = bytes(self.rng.getrandbits(8) for _ in range(message.length))
        return can.Message(arbitration_id=message.frame_id, is_extended_id=message.is_extended_frame,
                           data=data)

    def _replayed_frame(self) -> can.Message | None:
        """One of the last 500 frames heard ``replay_s`` or more before the newest."""
        if not self.heard:
            return None
        newest_old = bisect.bisect_right(self.heard, self.heard[-1][0] - self.replay_s, key=lambda e: e[0])
        if newest_old == 0:
            return None
        _, msg = self.heard[self.rng.randrange(max(0, newest_old - 500), newest_old)]
        return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                           data=bytes(msg.data))

    def _impostor_frame(self) -> can.Message:
        message = self.impostor
        values = {}
        e2e = e2e_signals(message)
        for s in message.signals:
            if s.name in e2e:
                values[s.name] = 0
            else:
                values[s.name] = s.maximum if self.impostor_value is None else self.impostor_value
        payload = bytearray(message.encode(values, scaling=True, strict=True))
        self.counter = next_counter(message, self.counter)
        return can.Message(arbitration_id=message.frame_id, is_extended_id=True,
                           data=protect(payload, self.counter, message))

    def on_tick(self, now):
        msg = self.frame()
        if msg is None:  # nothing heard to replay yet
            return
        msg.timestamp = now
        self.sent += 1
        self._send(msg)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", required=True, help="CAN matrix (DBC)")
    parser.add_argument("-i", "--interface", default="udp_multicast")
    parser.add_argument("-c", "--channel", default="239.74.163.2")
    parser.add_argument("--duration", type=float, default=2.0, help="run time [s]")
    parser.add_argument("--rate", type=float, default=2500.0, help="frames per second")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--impostor", default=None, help="message to imitate under a 29-bit ID")
    parser.add_argument("--replay", type=float, default=None, metavar="S",
                        help="send again frames of the matrix heard S seconds ago or earlier")
    args = parser.parse_args(argv)
    db = cantools.database.load_file(args.dbc, database_format="dbc", strict=True)
    babbler = Babbler(db, args.rate, args.seed, args.impostor, replay_s=args.replay)
    with can.Bus(interface=args.interface, channel=args.channel, receive_own_messages=False) as bus:
        babbler.start(0.0, bus.send)
        start = time.perf_counter()
        deadline = start
        while deadline - start < args.duration:
            babbler.on_tick(deadline - start)
            deadline += babbler.period_s
            spin_until(deadline, babbler.period_s)
    print(json.dumps({"sent": babbler.sent}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
