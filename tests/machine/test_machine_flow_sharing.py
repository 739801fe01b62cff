"""The flow-sharing rule in closed form: in pump saturation every post-compensated section gets
the same fraction of its demand, a pre-compensated one the fraction its load leaves (the
highest load starved first); out of saturation the pump holds the highest load plus its margin."""
import pytest
from scipy.optimize import brentq

from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.model import evaluated
from hydrahil.plants.machine.plant import MachinePlant
from hydrahil.plants.machine.presets import excavator, tractor
from hydrahil.plants.valve_cylinder import orifice_root

DT = 1e-3


def held(plant, percents, seconds):
    """Hold ``percents`` (function -> %) for ``seconds``; the plant's flows at the end."""
    for name, percent in percents.items():
        plant.set_section(name, percent)
    for _ in range(round(seconds / DT)):
        plant.advance(DT)
        assert not plant.end_stop
    return plant.flows()


def demands(plant):
    """Per open section: its demand, the rated flow times the spool's opening [m^3/s]."""
    out = {}
    for i, f in enumerate(plant.params.functions):
        opening = plant.state[L.PUMP_STATES + i * L.FUNCTION_STATES + L.SPOOL]
        if plant.commands[i] != 0.0:
            out[f.name] = (f.flow_a if opening > 0 else f.flow_b) * abs(opening)
    return out


def fractions(plant, flows):
    """Per open section: the flow it draws over its demand."""
    return {name: flows[L.PUMP_FLOWS + plant.params.names.index(name) * L.FUNCTION_FLOWS + L.SUPPLY_FLOW] / demand
            for name, demand in demands(plant).items()}


def load_pressures(plant):
    """Pressure of the port each section feeds [Pa]."""
    out = {}
    for i, f in enumerate(plant.params.functions):
        at = L.PUMP_STATES + i * L.FUNCTION_STATES
        out[f.name] = plant.state[at + (L.PRESSURE_A if plant.commands[i] >= 0 else L.PRESSURE_B)]
    return out


def available_flow(plant, flows):
    """Pump flow left for the sections [m^3/s]: delivered, less relief, unloading and what the
    supply line's compressibility takes."""
    params = plant.params
    dps = evaluated(plant.state, plant.commands, params.values)[0][L.PUMP_PRESSURE]
    return (flows[L.PUMP_FLOW] - flows[L.RELIEF_FLOW] - flows[L.UNLOAD_FLOW]
            - params.pump.volume / params.beta * dps)


def test_post_compensated_sections_share_the_same_fraction_in_saturation():
    plant = MachinePlant(excavator(), {"boom": 0.3, "arm": 0.3, "bucket": 0.2})
    checked = 0
    for step in range(6):
        flows = held(plant, {"boom": 100.0, "arm": 80.0, "bucket": 60.0, "swing": 50.0}, 0.1)
        if step < 2:
            continue   # the pump's swash still swinging out
        assert flows[L.SATURATED] == 1.0
        share = fractions(plant, flows)
        spread = max(share.values()) - min(share.values())
        closed_form = available_flow(plant, flows) / sum(demands(plant).values())
        ps, p_ls = plant.state[L.PUMP_PRESSURE], flows[L.LS_PRESSURE]
        margin = plant.params.pump.margin
        lam = plant.params.dp_lam
        by_drop = orifice_root(ps - p_ls, lam) / orifice_root(margin, lam)
        print(f"t={plant.t:.1f} s: fractions {', '.join(f'{n} {v:.6f}' for n, v in share.items())}; "
              f"available / demand {closed_form:.6f}; root((ps - pLS) / margin) {by_drop:.6f}")
        assert spread < 1e-12
        assert 0.2 < closed_form < 0.9   # really short of flow
        for value in share.values():
            assert value == pytest.approx(closed_form, rel=1e-9)
            assert value == pytest.approx(by_drop, rel=1e-12)
        checked += 1
    assert checked == 4


def pre_compensated_share(plant, ps):
    """Closed form: a pre-compensated section gets its demand while the pump exceeds its load by the
    compensator's setting, else the fraction root(ps - p_load) / root(setting)."""
    loads = load_pressures(plant)
    lam = plant.params.dp_lam
    return {f.name: min(1.0, orifice_root(max(ps - loads[f.name], 0.0), lam) / orifice_root(f.dp_rated, lam))
            if abs(c) > 0 else 0.0
            for f, c in zip(plant.params.functions, plant.commands, strict=True)}


def test_pre_compensated_sections_get_what_their_load_leaves_the_highest_load_first():
    plant = MachinePlant(tractor(), {"lift": 0.1, "tilt": 0.05, "top_link": 0.05})
    checked = 0
    for step in range(5):
        flows = held(plant, {"lift": 100.0, "tilt": 100.0, "top_link": 80.0, "fan": 100.0}, 0.1)
        if step < 1:
            continue
        assert flows[L.SATURATED] == 1.0
        share = fractions(plant, flows)
        ps = plant.state[L.PUMP_PRESSURE]
        expected = pre_compensated_share(plant, ps)
        for name, value in share.items():
            assert value == pytest.approx(expected[name], rel=1e-12, abs=1e-15)
        # the pump pressure the closed form gives: the flows it leaves fill what the pump delivers
        demand = demands(plant)
        available = available_flow(plant, flows)

        def shortfall(p, demand=demand, available=available):
            return sum(demand[n] * s for n, s in pre_compensated_share(plant, p).items()) - available

        solved = brentq(shortfall, 0.0, 400e5, xtol=1e-3)
        loads = load_pressures(plant)
        order = sorted(share, key=lambda n: loads[n], reverse=True)
        print(f"t={plant.t:.1f} s: ps {ps * 1e-5:.3f} bar (closed form {solved * 1e-5:.3f}); "
              + ", ".join(f"{n} at {loads[n] * 1e-5:.1f} bar gets {share[n]:.3f}" for n in order))
        assert solved == pytest.approx(ps, abs=1.0)
        assert [share[n] for n in order] == sorted(share.values())   # the higher the load, the less
        assert share[order[0]] < 0.1 and share[order[-1]] > 0.9   # the highest load starved, the lowest served
        checked += 1
    assert checked == 4


def test_ls_pump_holds_highest_load_plus_margin_out_of_saturation():
    plant = MachinePlant(excavator(), {"boom": 0.5, "arm": 0.5, "bucket": 0.3})
    flows = held(plant, {"boom": 40.0, "bucket": 30.0}, 1.0)
    assert flows[L.SATURATED] == 0.0
    loads = load_pressures(plant)
    ps, p_ls = plant.state[L.PUMP_PRESSURE], flows[L.LS_PRESSURE]
    margin = plant.params.pump.margin
    print(f"boom {loads['boom'] * 1e-5:.2f} bar, bucket {loads['bucket'] * 1e-5:.2f} bar, LS {p_ls * 1e-5:.2f} bar, "
          f"pump {ps * 1e-5:.3f} bar: margin {(ps - p_ls) * 1e-5:.4f} bar")
    assert p_ls == max(loads["boom"], loads["bucket"])
    # the boom's load pressure ramps as it rises: the PI controller follows the ramp 0.2 bar behind
    assert ps - p_ls == pytest.approx(margin, abs=0.25e5)
    share = fractions(plant, flows)
    lam = plant.params.dp_lam
    for value in share.values():   # each section meters its demand at the margin's drop
        assert value == pytest.approx(orifice_root(ps - p_ls, lam) / orifice_root(margin, lam), rel=1e-12)
        assert value == pytest.approx(1.0, abs=5e-3)


def test_unloading_valve_returns_what_the_sections_leave():
    plant = MachinePlant(tractor(), {"lift": 0.2, "tilt": 0.1, "top_link": 0.1})
    flows = held(plant, {"tilt": 50.0}, 0.5)
    pump = plant.params.pump
    ps, p_ls = plant.state[L.PUMP_PRESSURE], flows[L.LS_PRESSURE]
    excess = flows[L.PUMP_FLOW] - flows[L.SUPPLY_FLOW + L.PUMP_FLOWS + L.FUNCTION_FLOWS]
    print(f"tilt load {p_ls * 1e-5:.2f} bar, pump {ps * 1e-5:.3f} bar, unloaded {flows[L.UNLOAD_FLOW] * 6e4:.2f} l/min")
    assert flows[L.SATURATED] == 0.0
    assert ps == pytest.approx(p_ls + pump.margin + excess / pump.unload_gain, abs=0.05e5)
    assert fractions(plant, flows)["tilt"] == pytest.approx(1.0, abs=1e-9)


def test_a_pre_compensated_section_keeps_its_flow_beside_flow_sharing_ones():
    """Per section: the bucket made pre-compensated keeps its demand (its load is light) while boom,
    arm and swing share what is left."""
    params = excavator()
    bucket = params.function("bucket").with_overrides(compensation="pre", dp_rated=20e5)
    params = params.with_overrides(functions=(*params.functions[:2], bucket, params.functions[3]))
    plant = MachinePlant(params, {"boom": 0.3, "arm": 0.3, "bucket": 0.2})
    flows = held(plant, {"boom": 100.0, "arm": 100.0, "bucket": 60.0, "swing": 30.0}, 0.4)
    share = fractions(plant, flows)
    print(", ".join(f"{n} {v:.4f}" for n, v in share.items()))
    assert flows[L.SATURATED] == 1.0
    assert share["bucket"] == pytest.approx(1.0, abs=1e-12)
    shared = [share[n] for n in ("boom", "arm", "swing")]
    assert max(shared) - min(shared) < 1e-12 and shared[0] < 0.8
