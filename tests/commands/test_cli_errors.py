"""Bad input on the command line: one ``error:`` line, no traceback; exit 2 for a bad value, 1 for the rest."""
import os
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
    for frame_id in (2365526064, 2365526320, 2365526576, 2566856752):  # the plant's frames, source address 0x30
        text = text.replace(str(frame_id), str(frame_id - 0x30 + 0xFE))
    path.write_text(text)
    assert_one_line_error(hydrahil("demo", "--dbc", str(path), "--duration", "0.05", "--plot", "none"),
                          "source address 0xfe")


def test_no_bus_given_names_the_flags_and_the_demo(tmp_path):
    # no -i and no python-can config (an empty HOME and working directory, no CAN_* variables)
    env = {key: value for key, value in os.environ.items() if not key.startswith("CAN_")}
    env.update(HOME=str(tmp_path), XDG_CONFIG_HOME=str(tmp_path), PYTHONPATH=os.pathsep.join(sys.path))
    for command in ("plant", "controller"):
        result = subprocess.run([sys.executable, "-m", "hydrahil", command, "--duration", "0.1"], cwd=tmp_path,
                                env=env, capture_output=True, text=True, timeout=60)
        for flag in ("-i virtual", "-i udp_multicast", "-i socketcan -c vcan0", "hydrahil demo"):
            assert_one_line_error(result, flag, 1)


def test_a_missing_socketcan_names_the_udp_multicast_fallback():
    from hydrahil.cli import bus_hint

    hint = bus_hint("cannot open bus {'interface': 'socketcan', 'channel': 'vcan0'}: "
                    "[Errno 97] Address family not supported by protocol")
    assert hint is not None and "no SocketCAN" in hint
    assert "-i udp_multicast" in hint and "-i virtual" in hint and "hydrahil demo" in hint
    hint = bus_hint("cannot open bus {'interface': 'socketcan', 'channel': 'vcan0'}: [Errno 19] No such device")
    assert hint is not None and "ip link add dev vcan0 type vcan" in hint and "-i udp_multicast" in hint
    assert bus_hint("cannot open bus {'interface': 'pcan'}: driver not loaded") is None   # says it itself


@pytest.mark.parametrize("argv, help_of, suggestion", [
    (["demo", "--durration", "5"], "hydrahil demo --help", "did you mean --duration?"),
    (["sweep", "--seds", "2"], "hydrahil sweep --help", "did you mean --seeds?"),
    (["tune", "pso", "--itrations", "3"], "hydrahil tune pso --help", "did you mean --iterations?"),
    (["matrix", "check", "--bindng", "x.toml"], "hydrahil matrix check --help", "did you mean --binding?"),
])
def test_an_unknown_flag_names_the_subcommands_help_and_the_closest_flag(argv, help_of, suggestion):
    result = hydrahil(*argv)
    assert_one_line_error(result, f"(see '{help_of}')", 2)
    assert suggestion in result.stderr


def test_an_unknown_plant_parameter_lists_the_valid_names():
    result = hydrahil("demo", "--param", "nosuch=1", "--duration", "0.1", "--plot", "none")
    assert_one_line_error(result, "unknown plant parameter(s): nosuch", 2)
    from dataclasses import fields

    from hydrahil.plants.valve_cylinder import ValveCylinderParams
    assert all(f.name in result.stderr for f in fields(ValveCylinderParams))


@pytest.mark.parametrize("argv", [["--debug", "demo", "--param", "nosuch=1", "--plot", "none"],
                                  ["demo", "--param", "nosuch=1", "--plot", "none", "--debug"]])
def test_debug_shows_the_traceback_before_or_after_the_subcommand(argv):
    result = hydrahil(*argv)
    assert result.returncode != 0 and "Traceback" in result.stderr and "ConfigError" in result.stderr


@pytest.mark.parametrize("argv, suggestion", [(["demoo"], "did you mean demo?"),
                                              (["demo", "--model", "valve-cylnder"], "did you mean valve-cylinder?")])
def test_a_mistyped_choice_gets_the_closest_one(argv, suggestion):
    assert_one_line_error(hydrahil(*argv), suggestion, 2)


def test_printed_gains_given_to_a_law_without_them_name_the_law_that_has_them():
    assert_one_line_error(hydrahil("demo", "--gains", "eq35", "--plot", "none"),
                          "law robust-pi (it takes no printed gain set); give --law robust-pi-printed with it", 2)


@pytest.mark.parametrize("argv", [["demo", "--plot", "{missing}/run.png"], ["study", "--plot", "{missing}/s.png"],
                                  ["sweep", "--csv", "{missing}/runs.csv"], ["sweep", "--plot", "{folder}"]])
def test_an_output_file_that_cannot_be_written_is_refused_before_the_run(argv, tmp_path):
    argv = [arg.format(missing=tmp_path / "no-such-folder", folder=tmp_path) for arg in argv]
    result = hydrahil(*argv)
    assert_one_line_error(result, f"(see 'hydrahil {argv[0]} --help')", 2)
    assert "does not exist; create it" in result.stderr or "is a folder" in result.stderr


def test_a_figure_that_cannot_be_written_is_an_output_error(tmp_path):
    import matplotlib.pyplot as plt

    from hydrahil.errors import OutputError
    from hydrahil.metrics.trace_plot import save_figure

    not_a_folder = tmp_path / "file.txt"
    not_a_folder.write_text("")
    with pytest.raises(OutputError, match=r"cannot write the figure .*file\.txt/run\.png"):
        save_figure(plt.figure(), not_a_folder / "run.png")


def test_a_log_suffix_without_a_writer_names_the_ones_there_are(tmp_path):
    from hydrahil.run_spec import LOG_SUFFIXES

    result = hydrahil("demo", "--log", str(tmp_path / "frames.xyz"), "--duration", "0.1", "--plot", "none")
    assert_one_line_error(result, f"give a file ending in one of {LOG_SUFFIXES}", 2)
