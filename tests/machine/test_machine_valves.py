"""Relief valves cap the pressures, the pump's cut-off holds a stalled function, end stops hold,
and oil is conserved: at steady motion the pump's flow is what the sections draw and each
cylinder moves at its inflow over its area."""
import math

import pytest

from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.plant import MachinePlant
from hydrahil.plants.machine.presets import excavator, tractor

DT = 1e-3


def run(plant, percents, seconds, track=()):
    """Hold ``percents`` for ``seconds``; the largest value of each state index in ``track``."""
    for name, percent in percents.items():
        plant.set_section(name, percent)
    peaks = dict.fromkeys(track, -math.inf)
    for _ in range(round(seconds / DT)):
        plant.advance(DT)
        for index in track:
            peaks[index] = max(peaks[index], plant.state[index])
    return peaks


def at(plant, name, state):
    return L.PUMP_STATES + plant.params.names.index(name) * L.FUNCTION_STATES + state


def test_pump_cut_off_holds_a_stalled_cylinder():
    plant = MachinePlant(excavator(), {"boom": 0.5, "arm": 0.5, "bucket": 0.6})
    peaks = run(plant, {"bucket": 100.0}, 1.5, track=(L.PUMP_PRESSURE,))
    pump = plant.params.pump
    late = []
    for _ in range(500):
        plant.advance(DT)
        late.append(plant.state[L.PUMP_PRESSURE])
    print(f"bucket at its end stop: pump {min(late) * 1e-5:.2f}..{max(late) * 1e-5:.2f} bar over 0.5 s "
          f"(peak at the stop {peaks[L.PUMP_PRESSURE] * 1e-5:.2f}), displacement {plant.state[L.PUMP_EPS] * 100:.3f} %")
    assert plant.end_stop and plant.state[at(plant, "bucket", L.POSITION)] == plant.params.function("bucket").stroke
    # near zero displacement the clipped PI controller circles the cut-off by a few bar
    assert max(abs(p - pump.cutoff) for p in late) < 3e5
    assert plant.flows()[L.RELIEF_FLOW] == 0.0
    assert plant.state[at(plant, "bucket", L.RATE)] == 0.0


def test_main_and_port_reliefs_cap_the_pressures_of_a_fixed_pump():
    plant = MachinePlant(tractor(), {"lift": 0.55, "tilt": 0.1, "top_link": 0.1})
    port_a = at(plant, "lift", L.PRESSURE_A)
    peaks = run(plant, {"lift": 100.0}, 1.5, track=(L.PUMP_PRESSURE, port_a))
    pump, lift = plant.params.pump, plant.params.function("lift")
    flows = plant.flows()
    cap = pump.relief + pump.max_flow / pump.relief_gain
    port_cap = lift.port_relief + lift.flow_a / lift.port_relief_gain
    print(f"lift at its end stop: pump {plant.state[L.PUMP_PRESSURE] * 1e-5:.2f} bar (peak "
          f"{peaks[L.PUMP_PRESSURE] * 1e-5:.2f}, cap {cap * 1e-5:.2f}); port A peak {peaks[port_a] * 1e-5:.2f} bar "
          f"(cap {port_cap * 1e-5:.2f}); main relief {flows[L.RELIEF_FLOW] * 6e4:.1f} l/min")
    assert plant.end_stop
    assert pump.relief < plant.state[L.PUMP_PRESSURE] and peaks[L.PUMP_PRESSURE] <= cap
    assert lift.port_relief < plant.state[port_a] and peaks[port_a] <= port_cap
    assert flows[L.RELIEF_FLOW] > 0.1 * pump.max_flow


def test_swing_start_is_capped_by_its_port_relief():
    plant = MachinePlant(excavator(), {"boom": 0.5, "arm": 0.5, "bucket": 0.3})
    port_a = at(plant, "swing", L.PRESSURE_A)
    peaks = run(plant, {"swing": 100.0}, 0.6, track=(port_a,))
    swing = plant.params.function("swing")
    flows = plant.flows()
    print(f"swing start: port A peak {peaks[port_a] * 1e-5:.2f} bar against the relief's {swing.port_relief * 1e-5:.0f}")
    # the most the section can feed it: its rated flow at the drop the cut-off leaves above the relief
    most = swing.flow_a * math.sqrt((plant.params.pump.cutoff - swing.port_relief) / swing.dp_rated)
    assert swing.port_relief < peaks[port_a] <= swing.port_relief + most / swing.port_relief_gain
    assert flows[L.PUMP_FLOWS + 3 * L.FUNCTION_FLOWS + L.RELIEF_A] > 0.0


def test_oil_is_conserved_at_steady_motion():
    plant = MachinePlant(tractor(), {"lift": 0.2, "tilt": 0.1, "top_link": 0.05})
    run(plant, {"tilt": 60.0, "top_link": 50.0}, 0.8)
    flows = plant.flows()
    drawn = sum(flows[L.PUMP_FLOWS + i * L.FUNCTION_FLOWS + L.SUPPLY_FLOW] for i in range(4))
    unloaded = flows[L.UNLOAD_FLOW]
    print(f"pump {flows[L.PUMP_FLOW] * 6e4:.4f} l/min = sections {drawn * 6e4:.4f} + unloaded {unloaded * 6e4:.4f}")
    assert flows[L.PUMP_FLOW] == pytest.approx(drawn + unloaded + flows[L.RELIEF_FLOW], rel=1e-4)
    for name in ("tilt", "top_link"):
        f = plant.params.function(name)
        i = plant.params.names.index(name)
        q_a = flows[L.PUMP_FLOWS + i * L.FUNCTION_FLOWS + L.PORT_A_FLOW]
        leak = flows[L.PUMP_FLOWS + i * L.FUNCTION_FLOWS + L.LEAK_FLOW]
        velocity = plant.state[at(plant, name, L.RATE)]
        print(f"{name}: v {velocity * 1e3:.4f} mm/s, (q_a - leak) / A {(q_a - leak) / f.area_a * 1e3:.4f} mm/s")
        assert velocity == pytest.approx((q_a - leak) / f.area_a, rel=1e-3)
