"""The closed loop an emulated guest can keep: 20 ms cycles and a softer oil column.

Under QEMU without KVM the guest's Python is about 20 times slower than the host's.
Two things then keep the valve-cylinder loop from running in real time there:

- the 1 ms cycles of ``dbc/valve_cylinder.dbc``; this variant of the matrix keeps every
  message, ID, signal and E2E field and multiplies each cycle time by 20 (sensor and
  command frames every 20 ms, status frames every 200 ms). ``robust-pi`` designs its
  gains for the command cycle it reads from the matrix, so the controller runs the
  sampled-data law designed for 20 ms;
- the plant's physics: with Table 1's bulk modulus the oil column rings at about
  550 rad/s and RK4 needs some 2000 substeps per simulated second, which cost 1.3 to
  1.6 times real time in the guest (measured) at any cycle. ``PLANT_PARAMS`` makes the
  oil 100 times softer (hydraulic mode near 56 rad/s, about 6 times fewer substeps):
  the guest then keeps every 20 ms tick. The law is still the one designed for Table 1;
  ``test_slow_matrix.py`` checks on the host that it is stable on this plant and
  settles it.

``python tests/vcan/slow_matrix.py`` designs (and caches on disk) that law on the host,
so the guest does not spend minutes designing it; ``tests/vcan/run`` does this first.
"""
from __future__ import annotations

from pathlib import Path

import cantools

REPO = Path(__file__).resolve().parents[2]
DBC = REPO / "dbc" / "valve_cylinder.dbc"
#: Every ``GenMsgCycleTime`` is multiplied by this: 1 ms -> 20 ms, 10 ms -> 200 ms.
CYCLE_FACTOR = 20
#: ``--param`` overrides of the plant: oil 100 times softer than Table 1's 689 MPa.
PLANT_PARAMS = {"beta": 6.89e6}
#: What the 0.1 m step must show, in lockstep on the host and on the guest's vcan0. Seen in
#: lockstep: settled in 0.80 s, 3.0 % overshoot, final error 9 um; on the guest (every
#: tick kept, command 2.9 ms after its sensor set at the median, 9 ms p99 instead of
#: 0.3 ms in lockstep): 0.87 s, 5.4 %, 4 um.
SETTLING_S = 1.5
OVERSHOOT_PCT = 10.0
FINAL_ERROR_M = 1e-3


def write_slow_matrix(path: str | Path, factor: int = CYCLE_FACTOR, source: str | Path = DBC) -> Path:
    """Write the matrix ``source`` (default ``dbc/valve_cylinder.dbc``) with each cycle time
    [ms] times ``factor`` to ``path``; a cycle from the ``GenMsgCycleTime`` default becomes
    the message's own attribute."""
    database = cantools.database.load_file(str(source))
    for message in database.messages:
        cycle_ms = message.cycle_time * factor
        message.cycle_time = cycle_ms
        if "GenMsgCycleTime" in message.dbc.attributes:
            message.dbc.attributes["GenMsgCycleTime"].value = cycle_ms
    path = Path(path)
    path.write_text(database.as_dbc_string())
    return path


def plant_param_args() -> list[str]:
    """``PLANT_PARAMS`` as ``hydrahil plant`` / ``hydrahil demo`` arguments."""
    return [arg for name, value in PLANT_PARAMS.items() for arg in ("--param", f"{name}={value:g}")]


if __name__ == "__main__":
    import sys
    import tempfile

    sys.path.insert(0, str(REPO))
    from hydrahil.nodes.factory import build_controller_node

    with tempfile.TemporaryDirectory() as folder:
        node = build_controller_node(dbc=write_slow_matrix(Path(folder) / "valve_cylinder_slow.dbc"))
        print(f"robust-pi designed for a {node.law.cycle_s * 1e3:g} ms cycle")
