"""``bench/stream.py`` measures what it says: both ways, the stream's datagrams all arriving."""
from bench.stream import measure


def test_the_bench_runs_both_ways_and_counts_the_datagrams():
    result = measure(duration_s=1.0, rounds=1, rate_hz=20.0)
    for name in ("without", "with"):
        assert 0 < result[name]["plant_late_p50_us"] <= result[name]["plant_late_p99_us"]
    sent = result["datagrams"]
    assert 2 * 20 * 0.75 <= sent["sent"] <= 2 * 21   # two nodes at 20 Hz for 1 s
    assert sent["received"] == sent["sent"] and sent["dropped"] == 0
    assert result["p99_ratio"] == result["with"]["plant_late_p99_us"] / result["without"]["plant_late_p99_us"]
