"""hydrahil.testing imports without pytest; the ``hil_plant`` fixture lives in the pytest plugin."""
import subprocess
import sys

from hydrahil import pytest_plugin, testing

WITHOUT_PYTEST = """
import sys
sys.modules["pytest"] = None          # any "import pytest" now raises ImportError
import hydrahil.testing
assert hydrahil.testing.PlantUnderTest
try:
    import hydrahil.pytest_plugin
except ImportError:
    print("fixture needs pytest")
"""


def test_testing_imports_without_pytest():
    done = subprocess.run([sys.executable, "-c", WITHOUT_PYTEST], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[0] == "fixture needs pytest"


def test_fixture_lives_in_the_plugin_not_in_testing():
    assert callable(pytest_plugin.hil_plant)
    assert "hil_plant" not in vars(testing)


def test_plugin_loads_without_the_emulator():
    probe = "import sys, hydrahil.pytest_plugin; print('hydrahil.testing' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.strip() == "False"
