"""SI unit strings as exponents of the base units of an FMI ``<BaseUnit>``.

A unit is a product of atoms with integer powers, ``/`` dividing by the product that
follows it (``N s/m``, ``m^3/(s Pa)``, ``rad/s/V``, ``m V^-1 s^-3``); ``1`` and ``-``
are dimensionless. Atoms: the base units ``kg m s A K mol cd rad`` and the derived
``N Pa J W V``.
"""
from __future__ import annotations

import re

from hydrahil.errors import ConfigError

#: The base units of FMI's ``<BaseUnit>``, in its attribute order.
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

_DERIVED: dict[str, dict[str, int]] = {
    "N": {"kg": 1, "m": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}
_TOKEN = re.compile(r"\s*(?:(?P<atom>[A-Za-z]+|1|-)(?:\^(?P<power>-?\d+))?|(?P<op>[/()*]))")


def base_exponents(unit: str) -> dict[str, int]:
    """The non-zero base-unit exponents of ``unit`` (``{}``: dimensionless).

    Raises
    ------
    ConfigError
        A unit this grammar does not read.
    """
    tokens = _tokens(unit)
    exponents, rest = _quotient(tokens, unit)
    if rest:
        raise ConfigError(f"unit {unit!r}: unexpected {rest[0]!r}")
    return {name: power for name, power in exponents.items() if power}


def _tokens(unit: str) -> list[tuple[str, int]]:
    tokens, position = [], 0
    while position < len(unit.rstrip()):
        match = _TOKEN.match(unit, position)
        if match is None or match.end() == position:
            raise ConfigError(f"unit {unit!r}: cannot read it from {unit[position:]!r}")
        tokens.append((match["atom"] or match["op"], int(match["power"] or 1)))
        position = match.end()
    return tokens


def _quotient(tokens: list[tuple[str, int]], unit: str) -> tuple[dict[str, int], list[tuple[str, int]]]:
    """``product ('/' product)*`` from the front of ``tokens``; returns the rest."""
    total, tokens = _product(tokens, unit)
    while tokens and tokens[0][0] == "/":
        divisor, tokens = _product(tokens[1:], unit)
        total = _combined(total, divisor, -1)
    return total, tokens


def _product(tokens: list[tuple[str, int]], unit: str) -> tuple[dict[str, int], list[tuple[str, int]]]:
    total: dict[str, int] = {}
    factors = 0
    while tokens and tokens[0][0] not in ("/", ")"):
        token, power = tokens[0]
        if token == "*":
            tokens = tokens[1:]
            continue
        if token == "(":
            inner, tokens = _quotient(tokens[1:], unit)
            if not tokens or tokens[0][0] != ")":
                raise ConfigError(f"unit {unit!r}: unclosed parenthesis")
            total = _combined(total, inner, 1)
        else:
            total = _combined(total, _atom(token, unit), power)
        tokens = tokens[1:]
        factors += 1
    if not factors:
        raise ConfigError(f"unit {unit!r}: a factor is missing")
    return total, tokens


def _atom(name: str, unit: str) -> dict[str, int]:
    if name in ("1", "-"):
        return {}
    if name in BASE_UNITS:
        return {name: 1}
    if name in _DERIVED:
        return _DERIVED[name]
    raise ConfigError(f"unit {unit!r}: {name!r} is no SI unit this export knows ({', '.join(BASE_UNITS + tuple(_DERIVED))})")


def _combined(left: dict[str, int], right: dict[str, int], sign: int) -> dict[str, int]:
    out = dict(left)
    for name, power in right.items():
        out[name] = out.get(name, 0) + sign * power
    return out
