"""EHA with servo-valve dynamics (ch. 2): the emulator's plant against scipy Radau; the
flatness law in successive loops, ideal and over CAN in lockstep."""
import json
import math

import numpy as np
import pytest
from radau_reference import radau_held

from hydrahil.cli import main
from hydrahil.controllers.flatness import FlatnessLaw
from hydrahil.controllers.references import parse_reference
from hydrahil.drives import EHA
from hydrahil.errors import ConfigError
from hydrahil.lockstep_run import run_lockstep
from hydrahil.metrics.tracking import measured_errors
from hydrahil.nodes.factory import load_matrix
from hydrahil.plants.eha import (
    EHAParams,
    EHAPlant,
    derivatives,
    equilibrium_state,
    hydraulic_frequency,
    spectral_bound,
    state_from_signals,
)
from hydrahil.plants.integrators import jacobian
from hydrahil.run_spec import RunSpec
from hydrahil.sim.drive_loop import run_sampled_loop

P = EHAParams()
DT = 1e-3
SETPOINTS = "smoothstep:0,0.05,0.15,0.1,0.02@1.5:0.5"


def test_parameters_reuse_table_1_and_document_the_valve():
    assert (P.Ps, P.m, P.b, P.k, P.Ap, P.be) == (17e6, 12.3, 250.0, 30e3, 6.33e-4, 689e6)
    assert P.Vt == pytest.approx(2 * 88.7e-6 + 6.33e-4 * 0.5)
    bandwidth_hz = 1.0 / (2 * math.pi * P.Tsv)
    assert 20.0 <= bandwidth_hz <= 120.0                 # a servo valve of some tens of Hz
    assert P.rated_opening == pytest.approx(1e-3)
    assert 300.0 < hydraulic_frequency(P) < 600.0
    with pytest.raises(ConfigError):
        EHAParams(Tsv=0.0)
    with pytest.raises(ConfigError):
        P.with_overrides(Ctl2=1.0)
    with pytest.raises(ConfigError):
        EHAPlant(x0=0.6)


def _emulated_p_loop(params, gain=400.0, target=0.05, t_end=0.3):
    """Sampled P loop on the emulator plant: the held voltages and the states after each cycle."""
    plant = EHAPlant(params)
    voltages, states = [], [list(plant.state)]
    while len(voltages) < round(t_end / DT):
        voltages.append(gain * (target - plant.state[0]))
        plant.apply_command({"ValveVoltage": voltages[-1]})
        plant.advance(DT)
        states.append(list(plant.state))
    return voltages, np.array(states)


@pytest.mark.parametrize("overrides", [{}, {"Tsv": 1e-3, "be": 1020e6}])
def test_p_loop_matches_radau_within_1um(overrides):
    params = P.with_overrides(**overrides)
    voltages, emulated = _emulated_p_loop(params)
    exact = radau_held(derivatives, equilibrium_state(params), voltages, params, DT, [1e-9, 1e-8, 1e-1, 1e-12])
    position_error = np.max(np.abs(emulated[:, 0] - exact[:, 0]))
    print(f"\n{overrides}: 50 mm P-loop step, max position error {position_error * 1e9:.1f} nm, "
          f"load pressure {np.max(np.abs(emulated[:, 2] - exact[:, 2])):.1f} Pa")
    assert exact[-1, 0] == pytest.approx(0.05, abs=5e-3) and position_error < 1e-6


def test_spectral_bound_covers_the_jacobian():
    worst = 0.0
    for x0 in (0.0, 0.1, 0.3):
        for xv in (0.0, 5e-4, -1e-3):
            for p_l in (0.0, 0.9 * P.Ps, -0.99 * P.Ps):
                state = equilibrium_state(P, x0)
                state[2:] = [p_l, xv]
                jac = jacobian(derivatives, state, (xv / P.Ksv,), P, [1e-3, 1e-2, 1e5, 1e-5])
                ratio = np.abs(np.linalg.eigvals(jac)).max() / spectral_bound(state, xv / P.Ksv, P)
                worst = max(worst, ratio)
    assert worst <= 1.0


def test_rest_leakage_creep_end_stop_and_sensor_units():
    tight = EHAPlant(P.with_overrides(Ctl=0.0), x0=0.1)
    plant = EHAPlant(x0=0.1)
    for _ in range(100):
        tight.advance(DT)
        plant.advance(DT)
    assert tight.state[0] == pytest.approx(0.1, abs=1e-12)      # the spring is held by P_L
    assert plant.state[0] < 0.1 and plant.state[2] < tight.state[2]   # leakage lets it creep back
    plant.apply_command({"ValveVoltage": -10.0})
    for _ in range(300):
        plant.advance(DT)
    assert plant.state[0] == 0.0 and plant.end_stop
    signals = plant.sensors()
    assert signals["SpoolPosition"] == pytest.approx(-100.0, abs=0.1)
    assert state_from_signals(signals, P) == pytest.approx(plant.state)


def test_flatness_tracks_smooth_setpoints_on_the_ideal_loop():
    run = run_sampled_loop(EHAPlant(), FlatnessLaw(delay_cycles=0), parse_reference(SETPOINTS), 6.0)
    rms = float(np.sqrt(np.mean(run.error ** 2)))
    print(f"\nflatness ideal: RMS {rms * 1e3:.4f} mm, max {np.abs(run.error).max() * 1e3:.4f} mm")
    assert rms < 0.05e-3 and np.abs(run.error).max() < 0.2e-3


def test_g3_guard_keeps_the_command_finite_at_zero_drop():
    law = FlatnessLaw()
    signals = {"PistonPosition": 0.1, "PistonVelocity": 0.0, "LoadPressure": P.Ps * 1e-5, "SpoolPosition": 0.0}
    u = law.step(signals, 0.2)["ValveVoltage"]
    assert math.isfinite(u) and abs(u) <= P.u_max


@pytest.fixture(scope="module")
def over_can():
    run = run_lockstep(RunSpec(model="eha", law="flatness", reference=SETPOINTS, duration_s=4.0, clock="virtual"))
    plant, controller = run.plant, run.controller
    return plant, controller, *measured_errors(controller.trace)


def test_flatness_is_stable_over_can_at_1khz(over_can):
    plant, controller, _t, e = over_can
    assert plant.state.name == "RUNNING" and controller.steps >= 3990
    rms, peak = float(np.sqrt(np.mean(e ** 2))), float(np.abs(e).max())
    u = controller.trace["ValveVoltage"]
    print(f"\nflatness over CAN: RMS {rms * 1e3:.4f} mm, max {peak * 1e3:.4f} mm, |du| max "
          f"{np.abs(np.diff(u)).max():.3f} V")
    assert rms < 0.05e-3 and peak < 0.2e-3
    assert np.abs(np.diff(u)).max() < 0.5
    assert sum(plant.inbox.rejected.values()) == 0


def test_step_setpoint_saturates_then_settles():
    run = run_lockstep(RunSpec(model="eha", law="flatness", reference="step:0.1", duration_s=1.5, clock="virtual"))
    plant, controller = run.plant, run.controller
    _t, e = measured_errors(controller.trace)
    assert abs(e[-1]) < 1e-5 and plant.state.name == "RUNNING"


def test_matrix_meets_the_contract():
    codec = load_matrix(EHA)
    assert codec.by_name["ValveVoltageFrame"].signal_names == ("ValveVoltage",)
    assert codec.signal("ValveVoltage").scale <= 1e-3 and codec.signal("PistonPosition").scale <= 1e-6
    assert {"PlantStatus", "ControllerStatus"} <= set(codec.by_name)
    assert len({c.data_id for c in codec.by_name.values()}) == len(codec.by_name)


def test_demo_runs_the_flatness_law_through_the_nodes(capsys):
    assert main(["demo", "--model", "eha", "--law", "flatness", "--clock", "virtual", "--duration", "0.5",
                 "--reference", SETPOINTS, "--plot", "none", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["model"] == "eha" and summary["reference"] == SETPOINTS
    assert math.isfinite(summary["itse"]) and summary["mse_mm2"] < 1e-3
