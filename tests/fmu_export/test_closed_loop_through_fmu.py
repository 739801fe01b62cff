"""An exported plant run back through ``--fmu`` closes the loop as the native plant does.

``hydrahil export-fmu --binding-out`` writes the FMU and the binding that runs it on the
drive's own matrix; ``hydrahil demo --clock virtual`` with that binding (the FMU plant,
stepped once per tick) and without it (the native plant) must give the same ITSE.
"""
from __future__ import annotations

import json

import pytest

from hydrahil.cli import main
from hydrahil.drives import DRIVES

#: Relative ITSE difference allowed between the FMU's loop and the native one.
ITSE_RTOL = 1e-6
CASES = [(model, "3.0") for model in DRIVES] + [("valve-cylinder", "2.0")]


def demo_summary(capsys, tmp_path, *argv: str) -> dict:
    capsys.readouterr()
    code = main(["demo", "--clock", "virtual", "--duration", "1", "--json",
                 "--plot", str(tmp_path / "demo.png"), *argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.parametrize(("model", "fmi"), CASES)
def test_exported_plant_through_fmu_gives_the_native_itse(capsys, tmp_path, model, fmi):
    fmu, binding = tmp_path / "plant.fmu", tmp_path / "plant.toml"
    assert main(["export-fmu", "--model", model, "--fmi", fmi, "-o", str(fmu), "--binding-out", str(binding)]) == 0
    native = demo_summary(capsys, tmp_path, "--model", model)
    through_fmu = demo_summary(capsys, tmp_path, "--model", model, "--binding", str(binding))
    # The FMU was the plant: one step per plant tick, as many ticks as the native plant's.
    assert through_fmu["fmu"]["steps"] >= through_fmu["plant_cycles"] == native["plant_cycles"] > 200, through_fmu
    assert through_fmu["fmu"]["failed"] is False
    assert through_fmu["itse"] == pytest.approx(native["itse"], rel=ITSE_RTOL), (native["itse"], through_fmu["itse"])
