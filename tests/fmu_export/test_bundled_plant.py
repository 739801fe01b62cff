"""An exported FMU runs the plant modules it carries: a Python without hydrahil imported
loads them from the FMU's resources and gets the same numbers."""
from __future__ import annotations

import json
import subprocess
import sys

import fmpy

# Each child ends by os._exit once its figures are out: once in CI, after a correct run had
# printed them, glibc aborted the interpreter's finalisation ("corrupted double-linked list",
# exit -6) with pythonfmu3's FMU binary still loaded. The run itself (simulate_fmu, freeing
# the instance) is all checked; the interpreter's teardown with a foreign FMU binary in it is not.

RUN = """
import json, os, sys
import fmpy
result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.02, start_values={"ValveCommand": 0.2, "m": 13.0})
plant = next(m for name, m in sys.modules.items() if name.endswith(".plants.valve_cylinder"))
print(json.dumps({"plant": plant.__file__, "x": list(result["state.x"])}), flush=True)
os._exit(0)   # see the note above RUN
"""


def test_a_python_without_hydrahil_runs_the_plant_the_fmu_carries(fmus, tmp_path):
    fmu = fmus.get("valve-cylinder", "3.0")
    done = subprocess.run([sys.executable, "-I", "-c", RUN, str(fmu)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    carried = json.loads(done.stdout.splitlines()[-1])
    assert "/resources/hydrahil_fmu_" in carried["plant"] and carried["plant"].endswith("/plants/valve_cylinder.py")
    here = fmpy.simulate_fmu(str(fmu), stop_time=0.02, start_values={"ValveCommand": 0.2, "m": 13.0})
    assert carried["x"] == list(here["state.x"]) and carried["x"][-1] > 1e-3


SEQUENCE = """
import os, sys
import fmpy
for path in sys.argv[1:]:
    result = fmpy.simulate_fmu(path, stop_time=0.003)
    print(len(result), flush=True)
os._exit(0)   # see the note above RUN
"""


def test_fmus_of_the_same_sources_run_one_after_the_other_in_one_python(fmus, tmp_path):
    # the second and third load the copy the first imported (its folder removed since)
    # and import plant and slave modules the first did not
    paths = [fmus.get("valve-cylinder", "3.0"), fmus.get("pump-cylinder", "2.0"), fmus.get("arm2", "3.0")]
    done = subprocess.run([sys.executable, "-I", "-c", SEQUENCE, *map(str, paths)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["4", "4", "4"]
