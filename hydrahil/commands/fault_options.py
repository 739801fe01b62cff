"""``--fault`` and ``--scenario``: faults for ``hydrahil demo`` and ``hydrahil plant``."""
from __future__ import annotations

import argparse

from hydrahil.faults import KINDS


def add_fault_arguments(parser: argparse.ArgumentParser) -> None:
    """``--fault`` (repeatable) and ``--scenario``; :func:`hydrahil.commands.common.run_spec` reads them."""
    group = parser.add_argument_group("faults (reactions expected of each: docs/safety.md)")
    group.add_argument("--fault", action="append", default=[], metavar="KIND:START:DURATION[:NAME=VALUE,...]",
                       help="inject a fault for DURATION seconds (inf: to the end) from START seconds; "
                            f"kinds: {', '.join(KINDS)}; e.g. drop:1.0:0.05:sender=controller "
                            "or noise:0:inf:signal=PressureA,sigma=2")
    group.add_argument("--scenario", default=None, metavar="FILE",
                       help="faults from a TOML or JSON file: [[fault]] tables of kind, start_s, duration_s "
                            "(default: inf) and the kind's options as keys of the same table, e.g. "
                            "kind = \"drop\", start_s = 1.0, duration_s = 0.05, sender = \"controller\"")
