"""Unit and meaning of each plant parameter, as its parameter class's source states them.

Every field of a drive's parameter dataclass carries a comment, inline or on the lines
just above it, whose first ``[...]`` is its SI unit and whose text before that is its
meaning: ``m: float = 12.3  # load mass [kg]``. The export reads them from there, so
the FMU says what the source says.
"""
from __future__ import annotations

import inspect
import re
from dataclasses import dataclass, fields

from hydrahil.errors import ConfigError

_FIELD = re.compile(r"^\s*(?P<name>\w+)\s*:\s*float\s*=.*?(?:#(?P<comment>.*))?$")
_COMMENT = re.compile(r"^\s*#(?P<text>.*)$")
_UNIT = re.compile(r"^(?P<description>[^\[]*)\[(?P<unit>[^\]]*)\]")


@dataclass(frozen=True)
class ParameterDoc:
    """One parameter's SI ``unit`` (``"-"``: dimensionless) and ``description``."""

    unit: str
    description: str


def parameter_docs(params_class: type) -> dict[str, ParameterDoc]:
    """Unit and meaning of every field of ``params_class``, in field order.

    Raises
    ------
    ConfigError
        A field whose comment gives no ``[unit]``.
    """
    found: dict[str, ParameterDoc] = {}
    above: list[str] = []
    for line in inspect.getsource(params_class).splitlines():
        comment = _COMMENT.match(line)
        if comment:
            above.append(comment["text"].strip())
            continue
        match = _FIELD.match(line)
        if match:
            for text in (match["comment"] or "", " ".join(above)):
                doc = _UNIT.match(text.strip())
                if doc:
                    found[match["name"]] = ParameterDoc(doc["unit"].strip(), doc["description"].strip(" ,:"))
                    break
        above = []
    names = [f.name for f in fields(params_class)]
    missing = [name for name in names if name not in found]
    if missing:
        raise ConfigError(f"{params_class.__name__}: no [unit] in the comment of {', '.join(missing)}")
    return {name: found[name] for name in names}
