"""``python -m bench.excavator`` prints its split and writes its figures (no timing asserted here)."""
import json

from bench import excavator


def test_bench_prints_the_split_per_part_and_writes_json(tmp_path, capsys):
    out = tmp_path / "excavator.json"
    assert excavator.main(["--seconds", "1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    for part in ("hydraulics", "valves", "sensors and pump", "commander", "driver and link", "total"):
        assert part in printed
    figures = json.loads(out.read_text())["lockstep"]
    split = figures["us_per_simulated_ms"]
    assert abs(sum(split.values()) - figures["total_us_per_simulated_ms"]) < 1e-6 * figures["total_us_per_simulated_ms"]
    assert figures["frames_per_s"] > 550            # POSnn and PRESS at 10 ms, PUMPS, AVnn, DM1 (after the claims)
    assert excavator.main(["--seconds", "0"]) == 2 and capsys.readouterr().err.startswith("error:")
