"""Two-joint arm: plant against Radau, command guard, flatness law tracking over CAN, bus load."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hydrahil.bus.busload import bus_load
from hydrahil.bus.link import CanLink
from hydrahil.cli import main
from hydrahil.drives import ARM2
from hydrahil.errors import ConfigError
from hydrahil.metrics.report import controller_summary
from hydrahil.nodes.factory import build_controller_node, build_plant_node, load_matrix
from hydrahil.plants.arm2 import Arm2Params, Arm2Plant, derivatives, rest_state, spectral_bound
from hydrahil.plants.integrators import jacobian
from hydrahil.runtime.lockstep import drive_nodes

DT = 1e-3
SETPOINTS = "smoothstep:0,0.5,-0.3@2:1.5|smoothstep:0,-0.6,0.4@2:1.5"  # [rad], joint 1 | joint 2


def test_plant_matches_radau_on_held_commands():
    p = Arm2Params()
    plant = Arm2Plant(p, x0=(0.3, 0.5))
    commands = [(30 * math.sin(2 * math.pi * 3 * k * DT), -20 * math.cos(2 * math.pi * 2 * k * DT))
                for k in range(400)]
    emulator = [plant.state]
    for u in commands:
        plant.apply_command({"ValveCommand1": u[0], "ValveCommand2": u[1]})
        plant.advance(DT)
        emulator.append(plant.state)
    state, reference = rest_state(p, 0.3, 0.5), [rest_state(p, 0.3, 0.5)]
    scale = np.array([1e-9, 1e-9, 1e-9, 1e-9, 1e-1, 1e-12, 1e-1, 1e-12])
    for u in commands:
        state = solve_ivp(derivatives, (0.0, DT), state, method="Radau", rtol=1e-10, atol=scale,
                          args=(u, p)).y[:, -1]
        reference.append(state)
    emulator, reference = np.array(emulator), np.array(reference)
    error = np.abs(emulator[:, [0, 2]] - reference[:, [0, 2]]).max()
    print(f"max |angle_emulator - angle_radau| = {error * 1e6:.4f} urad")
    assert np.ptp(reference[:, 0]) > 0.01 and np.ptp(reference[:, 2]) > 0.01
    assert error < 1e-6


def test_spectral_bound_covers_jacobian():
    p = Arm2Params()
    for angles in ((0.0, 0.0), (1.0, -1.0), (0.5, 2.0)):
        for xv in (0.0, 5e-4, 1e-3):
            state = rest_state(p, *angles)
            state[1], state[3], state[5], state[7] = 1.0, -1.5, xv, -xv
            u = (xv / p.Ksv, -xv / p.Ksv)
            jac = jacobian(derivatives, state, u, p, [1e-3, 1e-2, 1e-3, 1e-2, 1e5, 1e-5, 1e5, 1e-5])
            assert np.max(np.abs(np.linalg.eigvals(jac))) <= spectral_bound(state, u, p)


def test_rest_state_holds_gravity():
    plant = Arm2Plant(Arm2Params(Ctl=0.0), x0=(0.4, -0.2))  # with leakage the closed arm sags
    plant.fail_safe()
    plant.advance(0.05)
    assert plant.state[0] == pytest.approx(0.4, abs=1e-9) and plant.state[2] == pytest.approx(-0.2, abs=1e-9)


def test_bad_valve_commands_are_saturated_counted_and_never_integrated():
    plant = Arm2Plant()
    plant.apply_command({"ValveCommand1": 250.0, "ValveCommand2": float("inf")})
    assert plant.u == [100.0, 0.0]
    plant.apply_command({"ValveCommand1": float("nan"), "ValveCommand2": -300.0})
    assert plant.u == [0.0, -100.0]
    plant.advance(DT)
    assert all(math.isfinite(s) for s in plant.state)
    assert plant.guard.saturated == {"ValveCommand1": 1, "ValveCommand2": 1}
    assert plant.guard.rejected == {"ValveCommand1": 1, "ValveCommand2": 1}


def test_bad_parameters_are_refused():
    with pytest.raises(ConfigError):
        Arm2Params(l1=0.0)
    with pytest.raises(ConfigError):
        Arm2Plant(x0=(0.0, 3.0))


def test_matrix_fits_a_1khz_loop_on_1mbit(capsys):
    _, load = bus_load(load_matrix(ARM2), 1_000_000)
    assert load < 0.7
    assert main(["busload", "--model", "arm2"]) == 0
    assert "Joint2Hydraulics" in capsys.readouterr().out


def test_flatness_tracks_smooth_joint_setpoints_over_can():
    plant = build_plant_node("arm2")
    controller = build_controller_node("arm2", "flatness", SETPOINTS)
    stats = drive_nodes({"plant": plant, "controller": controller}, CanLink(1_000_000, seed=0), 6.0)
    summary = controller_summary(controller, stats["controller"], horizon_s=6.0)
    print("arm over CAN: max error [mrad]", np.round(np.array(summary["max_error"]) * 1e3, 3),
          "rms [mrad]", np.round(np.array(summary["rms_error"]) * 1e3, 3))
    assert plant.state.name == "RUNNING" and summary["rejected_total"] == 0
    assert max(summary["max_error"]) < 5e-3
    trace = controller.trace
    assert trace["Joint1Angle"][-1] == pytest.approx(-0.3, abs=1e-3)
    assert trace["Joint2Angle"][-1] == pytest.approx(0.4, abs=1e-3)
