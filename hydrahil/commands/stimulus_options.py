"""``--stimulus`` (plant inputs, parameters, reference and faults over the run, for ``demo`` and
``plant``) and ``--control`` (the control socket of a running ``plant``)."""
from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hydrahil.run_spec import RunSpec
    from hydrahil.stimulus.replay import ReplayNode


def add_stimulus_arguments(parser: argparse.ArgumentParser) -> None:
    """``--stimulus FILE``; :func:`hydrahil.commands.common.run_spec` reads it."""
    parser.add_argument("--stimulus", default=None, metavar="FILE",
                        help="TOML file scheduling plant inputs (load_force, supply_pressure), parameters, "
                             "the reference and faults as steps, ramps, tables and recorded signals "
                             "(README: Stimulus, replay and remote control)")


def add_control_argument(parser: argparse.ArgumentParser) -> None:
    """``--control PATH``: the plant listens there for ``hydrahil ctl`` (default: no socket)."""
    parser.add_argument("--control", default=None, metavar="PATH",
                        help="listen on a local Unix socket at PATH for 'hydrahil ctl PATH ...': set a "
                             "parameter or input, start or clear a fault, read the summary so far "
                             "(default: no socket)")


def add_replay_arguments(parser: argparse.ArgumentParser) -> None:
    """``--replay LOG`` and how its frames are chosen and renamed."""
    group = parser.add_argument_group("replay of a recording (README: Stimulus, replay and remote control)")
    group.add_argument("--replay", default=None, metavar="LOG",
                       help="send a recording's frames (python-can's formats) at their recorded times beside "
                            "the run, E2E counters and CRCs renewed per the DBC; the run's own messages left out")
    group.add_argument("--replay-dbc", default=None, metavar="DBC",
                       help="the DBC the recording's messages are protected by (default: the run's)")
    group.add_argument("--replay-map", action="append", default=[], metavar="OLD=NEW",
                       help="replay frames of OLD as NEW (frame IDs or message names; repeatable)")
    group.add_argument("--replay-only", action="append", default=[], metavar="ID|NAME",
                       help="replay only these recorded messages (repeatable)")
    group.add_argument("--replay-drop", action="append", default=[], metavar="ID|NAME",
                       help="never replay these recorded messages (repeatable)")


def replay_node(args: argparse.Namespace, spec: RunSpec) -> ReplayNode | None:
    """The :class:`~hydrahil.stimulus.replay.ReplayNode` of ``--replay`` for the run ``spec``; None without."""
    if getattr(args, "replay", None) is None:
        from hydrahil.errors import ConfigError
        given = [flag for flag in ("replay_dbc", "replay_map", "replay_only", "replay_drop") if getattr(args, flag, None)]
        if given:
            raise ConfigError(f"--{given[0].replace('_', '-')} acts on a replay: give --replay LOG")
        return None
    from hydrahil.restbus.setup import own_frame_ids
    from hydrahil.stimulus.replay import ReplayOptions, build_replay, parse_remap

    options = ReplayOptions(tuple(parse_remap(text) for text in args.replay_map), tuple(args.replay_only),
                            tuple(args.replay_drop))
    dbc = args.replay_dbc or spec.codec.path
    node = build_replay(args.replay, dbc, options, own_frame_ids(spec.drive, spec.codec))
    if node.counts.unsendable:
        print(f"warning: --replay {args.replay}: {node.counts.unsendable} frame(s) no CAN controller sends "
              "(ID out of range, too many bytes) left out", file=sys.stderr)
    return node


def stimulus_fields(args: argparse.Namespace, faults: tuple, reference: object) -> dict:
    """The :class:`~hydrahil.run_spec.RunSpec` fields ``--stimulus`` sets: ``stimulus``, and
    ``faults`` and ``reference`` with the file's (``faults``, ``reference``: those of the other flags)."""
    path = getattr(args, "stimulus", None)
    if path is None:
        return {}
    from hydrahil.errors import ConfigError
    from hydrahil.stimulus import load_stimulus

    stimulus = load_stimulus(path)
    fields: dict = {"stimulus": stimulus, "faults": tuple(stimulus.faults) + tuple(faults)}
    if stimulus.reference is not None:
        if reference is not None:
            raise ConfigError(f"{stimulus.path.name}: sets the reference, and so does --reference: give one")
        fields["reference"] = stimulus.reference
    return fields
