"""``--stimulus`` (plant inputs, parameters, reference and faults over the run, for ``demo`` and
``plant``) and ``--control`` (the control socket of a running ``plant``)."""
from __future__ import annotations

import argparse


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
