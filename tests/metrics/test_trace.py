"""Labelled traces: what the nodes record is read by name, with units, never by position."""
import copy
import pickle

import matplotlib.pyplot as plt
import numpy as np
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.cli import main
from hydrahil.drives import DRIVES
from hydrahil.errors import ConfigError
from hydrahil.metrics.plots import run_figure
from hydrahil.metrics.trace_plot import tracking_figure
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.trace import Column, LabelledTrace

ARM_SETPOINTS = "smoothstep:0,0.3@0.3:0.2|smoothstep:0,-0.3@0.3:0.2"  # [rad], at the new level from 0.5 s


def test_columns_are_read_by_name_and_follow_new_rows():
    trace = LabelledTrace([Column("t", "s", "time"), Column("x", "m", "state"), Column("u", "V", "input")])
    trace.append((0.0, 1.0, 5.0))
    assert list(trace["x"]) == [1.0]
    trace.append((0.001, 2.0, 6.0))
    assert list(trace["x"]) == [1.0, 2.0] and list(trace.time) == [0.0, 0.001] and len(trace) == 2
    assert trace.unit("u") == "V" and trace.label("x") == "x [m]" and trace.names("input") == ("u",)
    assert trace.to_numpy().shape == (2, 3)
    with pytest.raises(KeyError, match="columns: t, x, u"):
        trace["PistonPosition"]
    with pytest.raises(ValueError, match="first column"):
        LabelledTrace([Column("x", "m", "state")])


def test_appended_and_extended_rows_are_kept_in_order_whatever_was_read():
    trace = LabelledTrace([Column("t", "s", "time"), Column("x", "m", "state")])
    trace.append((0.0, 1.0))  # never read before the extend
    trace.extend(np.array([[1.0, 2.0], [2.0, 3.0]]))
    trace.append((3.0, 4.0))
    assert len(trace) == 4
    assert trace["t"].tolist() == [0.0, 1.0, 2.0, 3.0] and trace["x"].tolist() == [1.0, 2.0, 3.0, 4.0]
    trace.extend(np.array([[4.0, 5.0]]))
    assert trace.to_numpy().tolist()[-2:] == [[3.0, 4.0], [4.0, 5.0]]


def test_a_copied_or_unpickled_trace_appends_to_its_own_rows():
    trace = LabelledTrace([Column("t", "s", "time"), Column("x", "m", "state")])
    trace.append((0.0, 1.0))
    for twin in (copy.deepcopy(trace), pickle.loads(pickle.dumps(trace))):
        twin.append((1.0, 2.0))
        assert twin.to_numpy().tolist() == [[0.0, 1.0], [1.0, 2.0]]
    assert trace.to_numpy().tolist() == [[0.0, 1.0]]


@pytest.mark.parametrize("model", sorted(DRIVES))
def test_every_drive_labels_its_traces(model):
    drive = DRIVES[model]
    plant, controller = build_plant_node(model), build_controller_node(model)
    tracked = drive.tracked_signals()
    p, c = plant.trace, controller.trace
    assert p.names("state") == plant.plant.state_names
    assert all(p.unit(n) for n in p.names("state") + p.names("input"))
    assert set(tracked) <= set(p.names("output"))
    assert c.tracked() == tracked and c.names("measured") == tracked
    for name in tracked:
        assert c.unit(name) == c.unit(f"reference:{name}") == controller.codec.signal(name).unit
        assert p.unit(name) == c.unit(name)
    assert c.names("command") == tuple(s for m in drive.command_messages
                                        for s in controller.codec.by_name[m].signal_names)


def test_arm_trace_and_plot_keep_each_joint_in_its_column():
    plant = build_plant_node("arm2")
    controller = build_controller_node("arm2", reference=ARM_SETPOINTS)
    drive_nodes({"plant": plant, "controller": controller}, CanLink(1_000_000, seed=0), 0.58)
    c = controller.trace
    assert c["Joint1Angle"][-1] == pytest.approx(0.3, abs=0.02)
    assert c["Joint2Angle"][-1] == pytest.approx(-0.3, abs=0.02)
    assert np.abs(c["ValveCommand2"]).max() > 1.0  # [%], a column of its own
    fig = tracking_figure(plant, controller)
    try:
        labels = [ax.get_ylabel() for ax in fig.axes]   # the whole run's rows, then their zooms
        assert labels == ["Joint1Angle [rad]", "Joint2Angle [rad]", "held input [m]", "", "", ""]
        joint2 = np.concatenate([line.get_ydata() for line in fig.axes[1].get_lines()])
        assert np.abs(joint2).max() < 0.35  # angles in rad, no valve command in %
    finally:
        plt.close(fig)


def test_valve_plot_draws_named_columns():
    plant, controller = build_plant_node(), build_controller_node()
    drive_nodes({"plant": plant, "controller": controller}, CanLink(1_000_000, seed=0), 0.3)
    fig = run_figure(plant, controller)
    try:
        position = fig.axes[0].get_lines()[0].get_ydata()
        assert np.allclose(position, plant.trace["x"] * 1e3)
        assert fig.axes[0].get_ylabel() == "piston position [mm]"
        assert fig.axes[1].get_ylabel() == "chamber pressure [bar]"
    finally:
        plt.close(fig)


@pytest.mark.parametrize(("model", "reference", "tracks"), [
    ("arm2", "step:0.1", "tracks 2 (Joint1Angle, Joint2Angle)"),
    ("valve-cylinder", "step:0.1|step:0.2", "tracks 1 (PistonPosition)"),
])
def test_reference_without_one_value_per_axis_is_one_error_line(model, reference, tracks, capsys):
    code = main(["demo", "--model", model, "--clock", "virtual", "--duration", "0.1", "--plot", "none",
                 "--reference", reference])
    err = capsys.readouterr().err
    assert code != 0 and err.count("\n") == 1 and err.startswith("error: ") and tracks in err
    with pytest.raises(ConfigError, match="REF1|REF2" if model == "arm2" else "one reference"):
        build_controller_node(model, reference=reference)


@pytest.mark.parametrize("device", ["cia408", "cia402"])
def test_the_canopen_demo_plots_the_device_plant_and_the_master(device, tmp_path, capsys):
    # the plot reads the device's plant engine, which has no drive: the title is the master's
    png = tmp_path / "run.png"
    code = main(["demo", "--device", device, "--clock", "virtual", "--duration", "0.2", "--json", "--plot", str(png)])
    assert code == 0, capsys.readouterr().err
    assert png.read_bytes().startswith(b"\x89PNG")


def test_valve_plot_refuses_a_plant_without_a_rated_spool():
    plant, controller = build_plant_node("arm2"), build_controller_node("arm2", reference=ARM_SETPOINTS)
    with pytest.raises(TypeError, match="valve-cylinder plant, not Arm2"):
        run_figure(plant, controller)
