"""``plant --machine`` and ``controller --machine`` apply the host flags for their run and undo them after."""
import gc
import json
import os

from hydrahil.cli import main


def run_json(argv, capsys):
    code = main(argv)
    return code, json.loads(capsys.readouterr().out)


def test_the_machine_emulator_runs_with_the_collector_frozen_and_gets_it_back_after(capsys):
    assert gc.isenabled()
    channel = f"hydrahil-machine-host-{os.getpid()}"
    code, summary = run_json(["plant", "--machine", "excavator", "-i", "virtual", "-c", channel, "--duration", "0.6",
                              "--json", "--quiet"], capsys)
    assert code == 0 and summary["host"]["gc"] == "frozen" and summary["host"]["fifo"] == "not requested"
    assert gc.isenabled() and gc.get_freeze_count() == 0
    code, summary = run_json(["plant", "--machine", "excavator", "-i", "virtual", "-c", channel, "--duration", "0.6",
                              "--json", "--quiet", "--no-gc-freeze"], capsys)
    assert code == 0 and summary["host"]["gc"] == "enabled"


def test_the_machine_controller_runs_with_the_host_flags_too(capsys):
    code, summary = run_json(["controller", "--machine", "excavator", "-i", "virtual", "-c", "nobody-here",
                              "--duration", "0.3", "--json"], capsys)
    assert code == 1 and summary["host"]["gc"] == "frozen"                      # nobody heard: its error line
    assert gc.isenabled() and gc.get_freeze_count() == 0
