"""Long steps are never silent: a study counts points as they end, a slow step says what it does."""
from __future__ import annotations

import io
import threading
import time
from concurrent.futures import ThreadPoolExecutor

from hydrahil import study
from hydrahil.runtime.status_line import said_if_slow


def test_a_study_counts_each_point_when_it_ends_not_in_submission_order(monkeypatch):
    first_may_end = threading.Event()
    counted: list[int] = []

    def run_point(point, itse_ideal):
        if point.bitrate == 125_000:       # the first point submitted is the slowest
            assert first_may_end.wait(10)
        return point.bitrate

    def progress(done, total):
        counted.append(done)
        if done == total - 1:
            first_may_end.set()            # every other point was counted before the first ended

    monkeypatch.setattr(study, "run_point", run_point)
    monkeypatch.setattr(study, "ideal_itse", lambda *key: 1.0)
    base = study.study_spec(study.LAW, study.REFERENCE, 0.1, 0)
    points = [study.StudyPoint(b, 1.0, 1.0, None, base) for b in (125_000, 250_000, 500_000, 1_000_000)]
    with ThreadPoolExecutor(4) as pool:
        results = study.run_study(points, executor=pool, progress=progress)
    assert results == [125_000, 250_000, 500_000, 1_000_000]   # in the order of the points
    assert counted == [1, 2, 3, 4]


def test_a_slow_step_says_what_it_does_and_how_long_it_took():
    out = io.StringIO()
    with said_if_slow("sweep: compiling the lockstep loop", "about 30 s, once", stream=out, after_s=0.05):
        time.sleep(0.3)
    lines = out.getvalue().splitlines()
    assert lines[0] == "sweep: compiling the lockstep loop (about 30 s, once)"
    assert lines[1].startswith("sweep: compiling the lockstep loop: done in 0.")


def test_a_quick_step_says_nothing():
    out = io.StringIO()
    with said_if_slow("sweep: compiling the lockstep loop", stream=out, after_s=0.5):
        pass
    assert out.getvalue() == ""


def test_a_sweep_counts_each_chunk_when_it_ends(monkeypatch):
    from hydrahil import sweep

    first_may_end = threading.Event()
    counted: list[int] = []

    def run_chunk(part):
        if part[0] == 0:                   # the first chunk is the slowest
            assert first_may_end.wait(10)
        return [run * 10 for run in part]

    def progress(done, total):
        counted.append(done)
        if done == total - 2:
            first_may_end.set()

    monkeypatch.setattr(sweep, "run_chunk", run_chunk)
    with ThreadPoolExecutor(3) as pool:
        results = sweep.run_sweep(list(range(5)), pool, chunk=2, progress=progress)
    assert results == [0, 10, 20, 30, 40]
    assert counted == [1, 3, 5] or counted == [2, 3, 5], counted   # runs of the ended chunks: 2+1 before 2
