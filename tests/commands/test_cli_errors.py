"""Bad input on the command line: one ``error:`` line, no traceback; exit 2 for a bad value, 1 for the rest."""
import subprocess
import sys

import pytest

from hydrahil.drives import VALVE_CYLINDER


def hydrahil(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "hydrahil", *args], capture_output=True, text=True,
                          timeout=timeout)


def assert_one_line_error(result, fragment, code=None):
    """One ``error:`` line holding ``fragment``, no traceback, exit ``code`` (None: any but 0)."""
    assert result.returncode != 0 if code is None else result.returncode == code, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    assert fragment in lines[0]


@pytest.fixture()
def broken_dbc(tmp_path):
    path = tmp_path / "broken.dbc"
    path.write_text("VERSION \"\"\nBO_ 12 Oops 8 Plant\n SG_ x : 0|8@1+ (1,0) [0|1] \"\" ;;;\n")
    return path


@pytest.fixture()
def dbc_without_position(tmp_path):
    path = tmp_path / "no_position.dbc"
    text = VALVE_CYLINDER.dbc.read_text()
    path.write_text(text.replace(' SG_ PistonPosition : 24|20@1+ (1e-06,0) [0|0.5] "m" Controller\n', "")
                    .replace('CM_ SG_ 256 PistonPosition "Piston position from the retracted end stop.";\n', ""))
    return path


@pytest.mark.parametrize("command", ["plant", "controller"])
def test_missing_dbc(command, tmp_path):
    assert_one_line_error(hydrahil(command, "-i", "virtual", "--dbc", str(tmp_path / "none.dbc"),
                                   "--duration", "0.1"), "not found", 1)


@pytest.mark.parametrize("command", ["plant", "controller", "busload"])
def test_broken_dbc(command, broken_dbc):
    args = [command, "--dbc", str(broken_dbc)] + (["-i", "virtual"] if command != "busload" else [])
    assert_one_line_error(hydrahil(*args), "cannot load DBC", 1)


def test_dbc_missing_a_contract_signal(dbc_without_position):
    assert_one_line_error(hydrahil("plant", "-i", "virtual", "--dbc", str(dbc_without_position)),
                          "PistonPosition", 1)


def test_unknown_interface():
    assert_one_line_error(hydrahil("plant", "-i", "no-such-bus", "--duration", "0.1"), "interface", 2)


def test_interface_that_cannot_open():
    # a real interface name whose channel does not exist here
    assert_one_line_error(hydrahil("plant", "-i", "socketcan", "-c", "nocan9", "--duration", "0.1"),
                          "cannot open bus", 1)


@pytest.mark.parametrize("reference", ["wobble", "step:abc", "sine:", "multistep:", "step:0.1@-1"])
def test_nonsense_reference(reference):
    assert_one_line_error(hydrahil("controller", "-i", "virtual", "--reference", reference,
                                   "--duration", "0.1"), "reference", 2)


def test_unknown_law():
    assert_one_line_error(hydrahil("controller", "-i", "virtual", "--law", "magic", "--duration", "0.1"),
                          "unknown law", 2)


def test_bad_plant_parameter():
    assert_one_line_error(hydrahil("plant", "-i", "virtual", "--param", "m=-3", "--duration", "0.1"), "m", 2)
    assert_one_line_error(hydrahil("plant", "-i", "virtual", "--param", "mass=3", "--duration", "0.1"),
                          "unknown plant parameter", 2)


def test_help_explains_itself():
    for command in ("demo", "plant", "controller", "busload"):
        result = hydrahil(command, "--help")
        assert result.returncode == 0
        assert "--dbc" in result.stdout and "usage" in result.stdout
    assert "-i" in hydrahil("plant", "--help").stdout and "--bitrate" in hydrahil("plant", "--help").stdout


def test_bad_values_exit_2_before_anything_runs():
    # argparse's own usage error and a value the run specification refuses share the exit code
    assert_one_line_error(hydrahil("demo", "--clock", "sundial"), "invalid choice", 2)
    assert_one_line_error(hydrahil("demo", "--cycle-ms", "0.0001"), "0.5..100 ms", 2)
    assert_one_line_error(hydrahil("demo", "--model", "eha", "--gains", "eq35"), "printed gain set", 2)
    assert_one_line_error(hydrahil("plant", "-i", "virtual", "--x0", "2"), "x0", 2)


def test_j1939_matrix_whose_node_sends_from_the_null_address(tmp_path):
    from hydrahil.drives import DBC_DIR

    path = tmp_path / "null_address.dbc"
    text = (DBC_DIR / "valve_cylinder_j1939.dbc").read_text()
    for frame_id in (2365526064, 2365526320, 2566856752):  # the plant's frames, source address 0x30
        text = text.replace(str(frame_id), str(frame_id - 0x30 + 0xFE))
    path.write_text(text)
    assert_one_line_error(hydrahil("demo", "--dbc", str(path), "--duration", "0.05", "--plot", "none"),
                          "source address 0xfe")
