"""A UDP receiver on this machine for the live-stream tests: every datagram it got, in order."""
from __future__ import annotations

import json
import socket
import threading


class Receiver:
    """Datagrams sent to ``127.0.0.1:<port>`` (an ephemeral port) while a ``with`` block runs."""

    def __init__(self) -> None:
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1", 0))
        self.socket.settimeout(0.2)
        self.address = f"127.0.0.1:{self.socket.getsockname()[1]}"
        self.datagrams: list[bytes] = []
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Receiver:
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._done.set()
        self._thread.join()
        self.socket.close()

    def _run(self) -> None:
        while not self._done.is_set():
            try:
                self.datagrams.append(self.socket.recv(65536))
            except TimeoutError:
                continue

    def samples(self) -> list[dict]:
        """The datagrams as JSON objects."""
        return [json.loads(data) for data in self.datagrams]


def node_of(sample: dict) -> str:
    """The one node a datagram carries."""
    names = [key for key in sample if key not in ("timestamp", "stream")]
    assert len(names) == 1, sample
    return names[0]
