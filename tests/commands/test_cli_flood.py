"""A flood through ``hydrahil demo``: the run the CLI builds recovers as docs/safety.md promises."""
import json

from hydrahil.cli import main


def test_demo_recovers_from_a_flood(capsys):
    assert main(["demo", "--clock", "virtual", "--duration", "0.4", "--fault", "flood:0.1:0.05",
                 "--json", "--plot", "none"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["faults_opened"] == 1
    assert summary["reactions_failed"] == 0, summary["reactions"]
    assert any("recovers ok" in line for line in summary["reactions"]), summary["reactions"]
    assert summary["frames_refused"] > 0  # the flood filled the bounded transmit queues
    assert summary["plant_state"] == "running"
