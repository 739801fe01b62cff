"""``hydrahil matrix check``: what a CAN matrix (and a binding onto it) fits and costs, before any run.

Per message: its ID, length, cycle, frame length on the wire and protection; the
worst-case and mean bus load at the bit rate; with a binding, per model signal its
resolution and range in SI against what the model needs and the plant reaches, the
model signals left unbound (the law does without them), and the sensor cycles against
the law's. A range ``[0|0]`` is no range: the field's own span is judged instead. Only
what cannot work is refused, one ``error:`` line each: a model signal the law needs
without a binding (or bound to a signal the DBC lacks), a unit that does not convert,
a bound message that fails cantools' strict check, bound messages that exceed the bus;
each other message that fails the strict check is one ``warning:`` line. When the load
is above :data:`SUSTAINED_LOAD_LIMIT`, cycle times that fit are suggested.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from cantools.database.can import Database, Message, Signal

from hydrahil.bus.busload import frame_bits_mean, frame_bits_worst_case
from hydrahil.commands import SUMMARIES, common
from hydrahil.drives import DRIVES, Drive, get_drive
from hydrahil.errors import DbcError, HydrahilError
from hydrahil.matrix.binding import Binding, BoundMatrix, BoundSignal, bind_signal, check_needed, load_binding
from hydrahil.matrix.codec import broken_messages, build_protected, e2e_data_id, load_database, non_strict_warning
from hydrahil.matrix.contract import SignalContract
from hydrahil.matrix.units import to_si
from hydrahil.run_spec import RANGES, LinkSpec, spec_default

#: Sustained bus load treated as safe in practice [fraction of the bit rate].
SUSTAINED_LOAD_LIMIT = 0.7


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("matrix", help=SUMMARIES["matrix"],
                                   description=__doc__.splitlines()[0].split(": ", 1)[1])
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    check = actions.add_parser(
        "check", help="messages, bus load, protection and, with --binding, what each model signal gets",
        description="Report a DBC's messages (ID, bytes, cycle, bits on the wire, E2E or none) and its "
                    "worst-case and mean bus load; with --binding, each model signal's resolution and "
                    "range against the model's needs and the cycles against the law's. Refuses only "
                    "what cannot work, one error: line each.")
    check.add_argument("--dbc", default=None, metavar="FILE",
                       help="the matrix (default: the binding's DBC, else the model's own)")
    check.add_argument("--binding", default=None, metavar="FILE.toml", help="binding of the model's signals")
    check.add_argument("--model", default="valve-cylinder", choices=sorted(DRIVES),
                       help="emulated drive the binding is for (default: %(default)s)")
    check.add_argument("--law", default=None,
                       help="law the binding is for: it must bind what the law needs (default: the model's)")
    check.add_argument("-b", "--bitrate", type=common.in_range("bitrate"), default=spec_default("bitrate", LinkSpec),
                       metavar="BIT/S", help=f"bit rate, {RANGES['bitrate'].text()} (default: %(default)s)")
    check.add_argument("--json", action="store_true", help="print one JSON object")
    check.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    drive = get_drive(args.model)
    binding = load_binding(args.binding) if args.binding else None
    dbc = args.dbc or (binding.dbc if binding else None) or drive.dbc
    if args.law is not None:
        drive.law_class(args.law)  # an unknown law is refused with the valid names
    report = check_matrix(Path(dbc), args.bitrate, drive, binding, args.law)
    for line in report["warnings"]:
        print(f"warning: {line}", file=sys.stderr)
    if args.json:
        print(common.summary_json(report))
    else:
        print_report(report)
    for line in report["errors"]:
        print(f"error: {line}", file=sys.stderr)
    return 1 if report["errors"] else 0


def check_matrix(dbc: Path, bitrate: int, drive: Drive, binding: Binding | None = None,
                 law: str | None = None) -> dict:
    """The check of ``dbc`` at ``bitrate`` [bit/s] (with ``binding`` for ``drive`` run by ``law``,
    default the drive's) as one dict.

    ``errors`` lists what cannot work, ``warnings`` what works at a cost. A DBC that
    does not load is a :class:`DbcError`.
    """
    database = load_database(dbc)
    errors: list[str] = []
    warnings = [non_strict_warning(name, reason) for name, reason in broken_messages(database).items()]
    messages = [_message_line(database, m, dbc.name) for m in database.messages]
    for line in messages:
        if line["problem"]:
            warnings.append(f"message {line['name']}: {line['problem']}")
    report: dict = {"dbc": str(dbc), "bitrate": bitrate, "messages": messages,
                    "load": _load(messages, bitrate),
                    "unprotected": [m["name"] for m in messages if m["protection"] == "none"],
                    "errors": errors, "warnings": warnings}
    if binding is None:
        _judge_load(report["load"], messages, bitrate, "the matrix", warnings)
        return report
    where = f"{dbc.name} through {binding.path.name if binding.path else 'the binding'}"
    law = law or drive.default_law
    needed = drive.signals_needed(law)
    try:
        check_needed(where, binding, drive.contract, needed, law, drive.laws_served(binding.signals))
    except DbcError as exc:
        errors.append(str(exc))
    signals = []
    for item in drive.contract:
        if item.name not in binding.signals:
            continue
        target = binding.signals[item.name]
        try:
            bound = bind_signal(database, where, item.name, *target, item.unit, binding.units.get(target))
        except DbcError as exc:
            errors.append(str(exc))
            continue
        field = database.get_message_by_name(bound.message).get_signal_by_name(bound.dbc_signal)
        signals.append(_signal_line(item, bound, _field_span(field, bound), warnings))
    report["model"] = drive.name
    report["law"] = law
    report["binding"] = str(binding.path) if binding.path else None
    report["signals"] = signals
    report["unbound"] = [c.name for c in drive.contract if c.name not in binding.signals and c.name not in needed]
    if errors:
        return report
    try:
        matrix = BoundMatrix(dbc, binding, drive.contract, database, needed, law)
    except HydrahilError as exc:
        errors.append(str(exc))
        return report
    used = {*matrix.sensor_messages, *matrix.command_messages,
            *(m for m in (matrix.plant_status, matrix.controller_status) if m)}
    bound_lines = [m for m in messages if m["name"] in used]
    report["bound_load"] = _load(bound_lines, bitrate)
    report["bound_unprotected"] = list(matrix.unprotected)
    law_cycle = max(matrix.by_name[n].cycle_s for n in matrix.command_messages)
    report["law_cycle_ms"] = law_cycle * 1e3
    report["sensor_cycles_ms"] = {n: matrix.by_name[n].cycle_s * 1e3 for n in matrix.sensor_messages}
    for name, cycle_ms in report["sensor_cycles_ms"].items():
        if cycle_ms > law_cycle * 1e3 * (1 + 1e-9):
            warnings.append(f"sensor message {name} every {cycle_ms:g} ms is slower than the law's "
                            f"{law_cycle * 1e3:g} ms cycle: the law reuses its readings")
    if report["bound_load"]["worst_case"] > 1.0:
        errors.append(f"{where}: the bound messages need {report['bound_load']['worst_case']:.1%} of "
                      f"{bitrate} bit/s (worst case); {_suggestion(bound_lines, bitrate)}")
    else:
        _judge_load(report["bound_load"], bound_lines, bitrate, "the bound messages", warnings)
    return report


def _message_line(database: Database, message: Message, dbc_name: str) -> dict:
    """One message of the report: ID, bytes, cycle, bits on the wire, protection."""
    problem = None
    bits: int | None
    mean_bits: float | None
    try:
        bits = frame_bits_worst_case(message.length, message.is_extended_frame, message.is_fd)
        mean_bits = frame_bits_mean(message.length, message.is_extended_frame, message.is_fd)
    except ValueError as exc:
        bits = mean_bits = None
        problem = str(exc)
    protection = "none"
    if e2e_data_id(database, message) is not None:
        try:
            codec = build_protected(database, message, dbc_name)
            protection = f"E2E profile {codec.profile}, data ID {codec.data_id}"
        except (DbcError, ValueError, TypeError) as exc:
            protection = "E2E incomplete"
            problem = problem or str(exc).split(": ", 1)[-1]
    return {"name": message.name, "id": message.frame_id, "extended": message.is_extended_frame,
            "fd": message.is_fd, "bytes": message.length, "cycle_ms": message.cycle_time or 0,
            "bits": bits, "mean_bits": mean_bits, "protection": protection, "problem": problem}


def _load(lines: list[dict], bitrate: int) -> dict:
    """Worst-case and mean load of the cyclic ``lines`` [fraction of ``bitrate``]."""
    cyclic = [m for m in lines if m["cycle_ms"] and m["bits"] is not None]
    worst = sum(m["bits"] / (m["cycle_ms"] * 1e-3) for m in cyclic) / bitrate
    mean = sum(m["mean_bits"] / (m["cycle_ms"] * 1e-3) for m in cyclic) / bitrate
    return {"worst_case": worst, "mean": mean, "cyclic_messages": len(cyclic),
            "not_cyclic": [m["name"] for m in lines if not m["cycle_ms"]]}


def _judge_load(load: dict, lines: list[dict], bitrate: int, what: str, warnings: list[str]) -> None:
    if load["worst_case"] > SUSTAINED_LOAD_LIMIT:
        warnings.append(f"{what} need {load['worst_case']:.1%} of {bitrate} bit/s (worst case), more than "
                        f"the {SUSTAINED_LOAD_LIMIT:.0%} sustained load treated as safe; {_suggestion(lines, bitrate)}")


def _suggestion(lines: list[dict], bitrate: int) -> str:
    """Cycle times (whole ms, each the same multiple of its own) that bring the load to the limit."""
    cyclic = [m for m in lines if m["cycle_ms"] and m["bits"] is not None]
    worst = sum(m["bits"] / (m["cycle_ms"] * 1e-3) for m in cyclic) / bitrate
    factor = worst / SUSTAINED_LOAD_LIMIT
    suggested = {m["name"]: max(1, math.ceil(m["cycle_ms"] * factor - 1e-9)) for m in cyclic}
    load = sum(m["bits"] / (suggested[m["name"]] * 1e-3) for m in cyclic) / bitrate
    shown = ", ".join(f"{name} {ms} ms" for name, ms in list(suggested.items())[:8])
    more = f" and {len(suggested) - 8} more x{factor:.2g}" if len(suggested) > 8 else ""
    return f"cycles that fit: {shown}{more} ({load:.1%})"


def _field_span(field: Signal, bound: BoundSignal) -> tuple[float, float] | None:
    """Lowest and highest value the DBC field's raw bits carry [the model's unit]; None for a float."""
    if field.is_float:
        return None
    low = -(2 ** (field.length - 1)) if field.is_signed else 0
    high = 2 ** (field.length - 1) - 1 if field.is_signed else 2 ** field.length - 1
    ends = sorted((raw * field.scale + field.offset) / bound.factor for raw in (low, high))
    return ends[0], ends[1]


def _signal_line(item: SignalContract, bound: BoundSignal, span: tuple[float, float] | None,
                 warnings: list[str]) -> dict:
    """One bound model signal: resolution and range in SI against the model's needs.

    A signal with no range (``[0|0]``) is judged by its field's ``span`` [the model's unit].
    """
    si_factor, si_unit = to_si(item.unit)
    resolution_si, need_si = bound.scale * si_factor, item.resolution * si_factor
    fine = resolution_si <= need_si * (1 + 1e-9)
    if not fine:
        warnings.append(f"{item.name}: resolution {resolution_si:.3g} {si_unit} of {bound.message}."
                        f"{bound.dbc_signal} is coarser than the {need_si:.3g} {si_unit} the model resolves")
    ranged = bound.minimum is not None or bound.maximum is not None
    low, high = (bound.minimum, bound.maximum) if ranged else (span or (None, None))
    reach = []
    if item.minimum is not None and low is not None and low > item.minimum + _slack(item.minimum):
        reach.append(f"down to {item.minimum:g}")
    if item.maximum is not None and high is not None and high < item.maximum - _slack(item.maximum):
        reach.append(f"up to {item.maximum:g}")
    if reach:
        what = "range" if ranged else "no range; its field spans"
        consequence = "values saturate there" if ranged else "values beyond do not fit the field"
        warnings.append(f"{item.name}: {what} {_number(low)}..{_number(high)} {item.unit} of {bound.message}."
                        f"{bound.dbc_signal}, which does not reach {' and '.join(reach)} {item.unit} the plant "
                        f"reaches ({consequence})")
    return {"name": item.name, "sender": item.sender, "bound_to": f"{bound.message}.{bound.dbc_signal}",
            "dbc_unit": bound.dbc_unit, "unit": item.unit, "si_unit": si_unit,
            "resolution_si": resolution_si, "needed_resolution_si": need_si, "resolution_ok": fine,
            "minimum": bound.minimum, "maximum": bound.maximum, "field_span": None if ranged else span,
            "plant_reaches": [item.minimum, item.maximum], "range_ok": not reach}


def _number(value: float | None) -> str:
    """A range end as text (``-`` for none)."""
    return "-" if value is None else f"{value:g}"


def _slack(value: float) -> float:
    """Rounding slack of a range end converted between units."""
    return 1e-9 * max(1.0, abs(value))


def print_report(report: dict) -> None:
    """The report as text."""
    load = report["load"]
    print(f"{Path(report['dbc']).name}: {len(report['messages'])} messages at {report['bitrate']} bit/s")
    print(f"{'message':<24} {'id':>10} {'ext':>3} {'bytes':>5} {'cycle ms':>8} {'bits':>5} {'load':>7}  protection")
    for m in report["messages"][:200]:
        share = (m["bits"] / (m["cycle_ms"] * 1e-3) / report["bitrate"]) if m["cycle_ms"] and m["bits"] else None
        print(f"{m['name'][:24]:<24} {m['id']:>#10x} {'yes' if m['extended'] else 'no':>3} {m['bytes']:>5} "
              f"{m['cycle_ms'] or '-':>8} {m['bits'] if m['bits'] is not None else '-':>5} "
              f"{'-' if share is None else f'{share:.2%}':>7}  {m['protection']}")
    if len(report["messages"]) > 200:
        print(f"... and {len(report['messages']) - 200} more")
    print(f"bus load: worst case {load['worst_case']:.1%}, mean {load['mean']:.1%} "
          f"({load['cyclic_messages']} cyclic messages; {len(load['not_cyclic'])} without a cycle time)")
    if report["unprotected"]:
        print(f"unprotected (staleness by receive timeout only): {', '.join(report['unprotected'][:20])}"
              + (f" and {len(report['unprotected']) - 20} more" if len(report["unprotected"]) > 20 else ""))
    if "signals" not in report:
        return
    print(f"binding {report['binding']} for model {report['model']}, law {report['law']}:")
    width = max([28, *(len(s["bound_to"]) for s in report["signals"])])
    print(f"{'signal':<20} {'bound to':<{width}} {'unit':<12} {'resolution':>12} {'needed':>10}  range")
    for s in report["signals"]:
        print(f"{s['name']:<20} {s['bound_to']:<{width}} {s['dbc_unit'] + ' -> ' + s['unit']:<12} "
              f"{s['resolution_si']:>10.3g} {s['si_unit']:<1} {s['needed_resolution_si']:>8.3g} "
              f"{'ok' if s['resolution_ok'] else 'COARSE':<6}  {_range_text(s)} {'ok' if s['range_ok'] else 'SHORT'}")
    print(f"unbound (law {report['law']} does without; the plant does not send them): "
          f"{', '.join(report['unbound']) or 'none'}")
    if "bound_load" in report:
        b = report["bound_load"]
        print(f"bound messages: worst case {b['worst_case']:.1%}, mean {b['mean']:.1%}; law cycle "
              f"{report['law_cycle_ms']:g} ms; sensor cycles "
              + ", ".join(f"{n} {c:g} ms" for n, c in report["sensor_cycles_ms"].items()))
        print(f"bound and unprotected: {', '.join(report['bound_unprotected']) or 'none'}")


def _range_text(line: dict) -> str:
    """A signal line's range: the DBC's, else "no range" and the field's span."""
    if line["field_span"] is None and (line["minimum"] is not None or line["maximum"] is not None):
        return f"{_number(line['minimum'])}..{_number(line['maximum'])} {line['unit']}"
    span = line["field_span"]
    return "no range" + ("" if span is None else f" (field {span[0]:g}..{span[1]:g} {line['unit']})")
