"""``hydrahil export-fmu``: one of the book's plants as an FMI co-simulation FMU."""
from __future__ import annotations

import argparse
from pathlib import Path

from hydrahil.commands import SUMMARIES, common
from hydrahil.drives import DRIVES, get_drive
from hydrahil.errors import ConfigError, OutputError

DESCRIPTION = """Write the plant of a drive as an FMI co-simulation FMU (3.0 with pythonfmu3,
2.0 with pythonfmu; pip install "hydrahil[fmu-export]"), to run hydrahil's drive in
another tool (OpenModelica, Dymola, Simulink, FMPy). Its parameters are the plant's
(--param: their start values), its inputs the command signals, the load force and the
supply pressure where the model has them, its outputs every sensor signal and every state
(state.NAME), all in SI units with unit definitions (the CAN units as display units). Each
doStep holds the inputs and runs the plant's own advance, as the plant node does on a tick;
the default step is that tick. The FMU runs in the Python that loads it (numpy needed).
--binding-out writes the binding that runs the FMU back as the drive's plant."""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("export-fmu", help=SUMMARIES["export-fmu"], description=DESCRIPTION)
    parser.add_argument("--model", default="valve-cylinder", choices=sorted(DRIVES),
                        help="drive whose plant to export (default: %(default)s)")
    parser.add_argument("-o", "--output", required=True, type=common.output_file, metavar="FILE.fmu",
                        help="the FMU to write")
    parser.add_argument("--fmi", default="3.0", choices=("3.0", "2.0"),
                        help="FMI version (default: %(default)s)")
    parser.add_argument("--param", action="append", metavar="NAME=VALUE",
                        help="start value of a plant parameter in SI units, e.g. --param m=13.4")
    parser.add_argument("--binding-out", default=None, type=common.output_file, metavar="FILE.toml",
                        help="also write the binding file that runs the FMU as the drive's plant "
                             "(the drive's own matrix and an [fmu] table)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from hydrahil.fmu_export.binding import binding_text
    from hydrahil.fmu_export.builder import export_fmu

    output = Path(args.output)
    if output.suffix.lower() != ".fmu":
        raise ConfigError(f"-o {args.output}: an FMU file name ends in .fmu")
    interface = export_fmu(args.model, output, args.fmi, common.parse_params(args.param))
    parameters = [v for v in interface.variables if v.causality == "parameter"]
    inputs = [v.name for v in interface.variables if v.causality == "input"]
    print(f"wrote {output}: {args.model} plant, FMI {args.fmi} co-simulation, step {interface.tick_s * 1e3:g} ms; "
          f"{len(parameters)} parameters, inputs {', '.join(inputs)}, outputs {len(interface.of_kind('sensor'))} "
          f"sensors and {len(interface.of_kind('state'))} states")
    if args.binding_out is not None:
        binding = Path(args.binding_out)
        try:
            binding.write_text(binding_text(interface, get_drive(args.model), output, binding), encoding="utf-8")
        except OSError as exc:
            raise OutputError(f"cannot write the binding {binding}: {exc.strerror or exc}") from None
        print(f"wrote {binding}: the binding that runs {output.name} as the {args.model} plant")
    return 0
