"""Every error class lives in hydrahil/errors.py, under the one root."""
from __future__ import annotations

import ast
import builtins
from pathlib import Path

import hydrahil
from hydrahil import errors

PACKAGE = Path(hydrahil.__file__).parent
EXCEPTION_NAMES = {name for name, value in vars(builtins).items()
                   if isinstance(value, type) and issubclass(value, BaseException)}
EXCEPTION_NAMES |= {name for name, value in vars(errors).items()
                    if isinstance(value, type) and issubclass(value, BaseException)}


def _base_name(node: ast.expr) -> str:
    return node.attr if isinstance(node, ast.Attribute) else getattr(node, "id", "")


def test_no_error_class_is_defined_outside_errors_py():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path == PACKAGE / "errors.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef) and {_base_name(b) for b in node.bases} & EXCEPTION_NAMES:
                found.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name}")
    assert not found, "error classes outside hydrahil/errors.py: " + ", ".join(found)


def test_every_error_has_the_one_root():
    classes = [value for value in vars(errors).values()
               if isinstance(value, type) and issubclass(value, BaseException) and value.__module__ == errors.__name__]
    assert {c.__name__ for c in classes if not issubclass(c, errors.HydrahilError)} == set()


def test_moved_errors_still_import_from_where_users_found_them():
    from hydrahil.matrix.codec import NonFiniteSignal
    from hydrahil.matrix.compiled_codec import Unsupported
    from hydrahil.matrix.units import UnitError
    from hydrahil.plants.base import PlantDiverged

    assert NonFiniteSignal is errors.NonFiniteSignal and issubclass(NonFiniteSignal, ValueError)
    assert UnitError is errors.UnitError and issubclass(UnitError, ValueError)
    assert PlantDiverged is errors.PlantDiverged and issubclass(PlantDiverged, ArithmeticError)
    assert Unsupported is errors.Unsupported


#: The bare ValueErrors left, by the text their message starts with, and why no user meets
#: one as a traceback. Any other ``raise ValueError`` fails the test below: raise ConfigError
#: (or DbcError, EdsError) for a bad input, or add it here with its reason.
INTERNAL_VALUE_ERRORS = {
    # frame arithmetic on python-can Messages: python-can's own Message check raises ValueError,
    # and every frame hydrahil sends comes from a DBC that load_database has checked
    "classic CAN carries 0..8 data bytes, got ": "a python-can Message check",
    "CAN FD carries 0..64 data bytes, got ": "a python-can Message check",
    " CAN ID out of range: ": "a python-can Message check",
    "DLC out of range 0..15: ": "a python-can Message check",
    "CAN FD has no remote frames": "a python-can Message check",
    "error frames have no data-frame length": "a python-can Message check",
    "CAN FD frame: use frame_bits_fd": "a caller's mistake in the link model",
    "classic CAN frame: use frame_bits": "a caller's mistake in the link model",
    "CAN FD frame with bit-rate switch needs a data bit rate": "the nodes send FD frames without the switch",
    "node ": "CanLink.add_node of a name twice: the drivers name each node once",
    "submit at t=": "a driver going back in time on the link",
    "advance to t=": "a driver going back in time on the link",
    "window must be > 0 s, got ": "CanLink.load_timeline, called with a fixed window",
    "byte must be in range(0, 256)": "what cantools raises; the DBC's data IDs are checked as bytes",
    "not a J1939 identifier: priority ": "J1939Id of fields parsed from a 29-bit ID",
    "not a J1939 DTC: SPN ": "a Dtc built from the package's fault table or a parsed DM1",
    "no DTC for fault kind ": "fault_dtc of a kind the fault library does not have (every one has a DTC)",
    "a CTS window is 1..255 packets, got ": "a transport set up by a device, not from user input",
    "BAM packets are 50..200 ms apart, got ": "a transport set up by a device, not from user input",
    "a J1939 message holds at most ": "a device sending more than J1939-21 carries: a programming error",
    # readers in python-can's reader contract: log_files turns each into one ConfigError line
    "not a candump frame line: ": "caught by metrics.log_files",
    "[": "caught by metrics.log_files (a candump line cut short)",
    # a programming error in a class or call of the package, not an input
    "gain space ": "a GainSpace declared with lists of different lengths",
    ": held_command_names do not label its ": "a plant class declared inconsistently",
    "the first column of a trace is its time": "a LabelledTrace declared wrongly",
    "duplicate column names in ": "a LabelledTrace declared wrongly",
    "column ": "a LabelledTrace declared wrongly",
    "role ": "a LabelledTrace asked for a role it cannot have",
    "t and e must be 1-D arrays of the same length": "metrics of arrays the runs build",
    "t and x must have the same length": "metrics of arrays the runs build",
    "t and x must be 1-D arrays of the same length": "metrics of arrays the runs build",
    "watchdog_cycles: the spec has no controller cycle (cycle_s)": "called for node runs, which set cycle_s",
    # caught where raised: apply_host reports the refusal in its summary
    "NMT frame of ": "caught by CanopenSlave.on_frame, counted as malformed",
    "priority ": "caught by runtime.host.apply_host",
    "timer slack must be >= 1 ns, got ": "caught by runtime.host.apply_host",
}


def _message_start(call: ast.Call) -> str:
    arg = call.args[0] if call.args else None
    if isinstance(arg, ast.JoinedStr):
        return next((part.value for part in arg.values if isinstance(part, ast.Constant)), "")
    return arg.value if isinstance(arg, ast.Constant) and isinstance(arg.value, str) else ""


def test_every_bare_value_error_left_is_one_no_user_meets():
    unlisted = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call)
                    and _base_name(node.exc.func) == "ValueError"
                    and _message_start(node.exc) not in INTERNAL_VALUE_ERRORS):
                unlisted.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {_message_start(node.exc)!r}")
    assert not unlisted, "bare ValueErrors a user may meet as a traceback: " + ", ".join(unlisted)
