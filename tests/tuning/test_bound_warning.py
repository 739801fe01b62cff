"""A gain search that ends on its bounds says so: one ``warning:`` line naming every such gain."""
import json

import numpy as np
import pytest

from hydrahil.cli import main
from hydrahil.controllers.base import GainSpace
from hydrahil.gain_search import bound_warning, gain_space, gains_on_bounds
from hydrahil.tuning.population import SearchResult

SPACE = GainSpace(("lam", "eps", "k"), (10.0, 0.0, 0.0), (500.0, 10.0, 50.0), {"printed": (100.0, 1.0, 5.0)})


def test_every_gain_on_a_bound_is_named_with_its_side():
    assert gains_on_bounds(SPACE, [500.0, 3.0, 0.0]) == ["lam = 500 (upper bound)", "k = 0 (lower bound)"]
    assert gains_on_bounds(SPACE, [499.9, 1e-3, 25.0]) == []       # near is not on
    assert bound_warning(SPACE, [100.0, 1.0, 5.0]) is None
    warning = bound_warning(SPACE, [10.0, 10.0, 50.0])
    assert warning is not None and "\n" not in warning
    assert all(text in warning for text in ("lam = 10 (lower bound)", "eps = 10 (upper bound)",
                                            "k = 50 (upper bound)", "box lam 10..500, eps 0..10, k 0..50"))


@pytest.mark.parametrize("algorithm, model, law", [("pso", "identified", "pid"), ("sca", "identified", "pid")])
@pytest.mark.parametrize("ends_on_bounds", [True, False])
def test_tune_warns_once_when_the_search_ends_on_its_bounds(algorithm, model, law, ends_on_bounds, monkeypatch,
                                                            capsys):
    space = gain_space(model, law)
    assert space is not None
    best = np.array(space.high if ends_on_bounds else space.printed["printed"], dtype=float)

    def search(objective, low, high, **kwargs):
        return SearchResult(best=best, best_cost=1.0, history=[1.0], evaluations=1)

    monkeypatch.setattr(f"hydrahil.tuning.{algorithm}.{'particle_swarm' if algorithm == 'pso' else 'sine_cosine'}",
                        search)
    assert main(["tune", algorithm, "--model", model, "--law", law, "--duration", "0.05", "--executor", "thread",
                 "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["gains_tuned"] == dict(zip(space.names, best.tolist(), strict=True))
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    if ends_on_bounds:
        assert len(warnings) == 1
        assert all(f"{name} = {high:g} (upper bound)" in warnings[0] for name, high in zip(space.names, space.high,
                                                                                            strict=True))
    else:
        assert warnings == []
