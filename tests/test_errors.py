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
    from hydrahil.bus.codec import NonFiniteSignal
    from hydrahil.bus.packing import Unsupported
    from hydrahil.bus.units import UnitError
    from hydrahil.plants.base import PlantDiverged

    assert NonFiniteSignal is errors.NonFiniteSignal and issubclass(NonFiniteSignal, ValueError)
    assert UnitError is errors.UnitError and issubclass(UnitError, ValueError)
    assert PlantDiverged is errors.PlantDiverged and issubclass(PlantDiverged, ArithmeticError)
    assert Unsupported is errors.Unsupported
