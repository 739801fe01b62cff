"""Gain spaces are declared by the law classes; the searches and ``hydrahil tune`` derive them."""
import pytest

from hydrahil.cli import main
from hydrahil.drives import get_drive
from hydrahil.gain_search import PrintedGainObjective, gain_space, searchable_laws

SEARCHABLE = [("valve-cylinder", "robust-pi-printed"), ("valve-cylinder-j1939", "robust-pi-printed"),
              ("eha", "flatness"), ("identified", "pid"),
              ("identified", "fsmc")]


def test_the_searchable_laws_are_those_declaring_a_space():
    assert sorted(searchable_laws()) == sorted(SEARCHABLE)
    assert gain_space("identified", "fsmc").printed == {"printed": (259.30, 3.08, 10.97)}   # the book's Table 2
    assert gain_space("eha", "flatness").printed == {"default": (50.0, 150.0, 400.0, 600.0)}
    assert gain_space("pump-cylinder", "ndc") is None and gain_space("eha", "pid") is None


@pytest.mark.parametrize("model, law", [pair for pair in SEARCHABLE if pair[1] != "robust-pi-printed"])
def test_a_space_names_keyword_gains_of_its_law_starting_at_their_defaults(model, law):
    space = gain_space(model, law)
    (start,) = space.printed.values()
    assert all(lo <= x <= hi for lo, x, hi in zip(space.low, start, space.high, strict=False))
    get_drive(model).make_law(law, 1e-3, **dict(zip(space.names, space.high, strict=False)))   # the law takes them


def test_printed_law_space_holds_both_printed_sets_as_multipliers():
    space = gain_space("valve-cylinder", "robust-pi-printed")
    assert space.printed["eq35"] == pytest.approx((1.0, 1.0, 1.0, 1.0))
    k1, k2 = PrintedGainObjective.gains(space.printed["eq39"])
    law = get_drive("valve-cylinder").make_law("robust-pi-printed", 1e-3, gains="eq39")
    assert k1 == pytest.approx(tuple(law.K1)) and k2 == pytest.approx(law.K2)


def test_tune_refuses_a_law_without_a_space(capsys):
    assert main(["tune", "pso", "--model", "pump-cylinder", "--law", "ndc"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no gain search" in err and "--model identified --law fsmc" in err
