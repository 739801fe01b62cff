"""Two machines to run: a 20 t excavator on a load-sensing pump with flow sharing, and a
tractor's four remote valves on a fixed pump with an unloading valve.

Numbers are those of the machine classes named, rounded, from makers' public data sheets
where such figures are printed (cylinder bores and strokes, pump flow and pressures,
swing torque and speed); the linkage's pin distances, masses and the hose volumes are
assumptions chosen so that the cylinders' strokes give the joints their usual ranges and
the loads need the pressures such machines work at (docs/machine.md lists them).
"""
from __future__ import annotations

import math
from functools import partial

from hydrahil.errors import ConfigError
from hydrahil.plants.machine.parameters import (
    FunctionParams,
    JointParams,
    LinkageParams,
    MachineParams,
    PumpParams,
)

LITRE_PER_MIN = 1e-3 / 60.0
BAR = 1e5


def annulus(bore: float, rod: float = 0.0, count: int = 1) -> float:
    """Area of ``count`` pistons of diameter ``bore`` less a rod of diameter ``rod`` [m^2]."""
    return count * math.pi / 4.0 * (bore * bore - rod * rod)


def excavator() -> MachineParams:
    """A 20 t crawler excavator: boom (two 120/85 mm cylinders), arm (140/100 mm), bucket
    (120/85 mm) and swing motor on one 400 l/min load-sensing pump with post-compensated
    (flow-sharing) sections, LS margin 30 bar, cut-off 350 bar, reliefs at 380 bar."""
    margin = 30 * BAR
    section = partial(FunctionParams, dp_rated=margin, compensation="post", spool_lag=0.05, port_relief=380 * BAR)
    boom = section("boom", area_a=annulus(0.12, count=2), area_b=annulus(0.12, 0.085, count=2), stroke=1.25,
                          volume_a=3e-3, volume_b=3e-3, mass=200.0, damping=2e4, flow_a=300 * LITRE_PER_MIN,
                          flow_b=200 * LITRE_PER_MIN, dp_out_a=150 * BAR, dp_out_b=15 * BAR, joint="boom")
    arm = section("arm", area_a=annulus(0.14), area_b=annulus(0.14, 0.10), stroke=1.25, volume_a=2.5e-3,
                         volume_b=2.5e-3, mass=150.0, damping=1.5e4, flow_a=250 * LITRE_PER_MIN,
                         flow_b=250 * LITRE_PER_MIN, dp_out_a=40 * BAR, dp_out_b=40 * BAR, joint="arm")
    bucket = section("bucket", area_a=annulus(0.12), area_b=annulus(0.12, 0.085), stroke=0.8,
                            volume_a=2e-3, volume_b=2e-3, mass=100.0, damping=1e4, flow_a=150 * LITRE_PER_MIN,
                            flow_b=150 * LITRE_PER_MIN, dp_out_a=30 * BAR, dp_out_b=30 * BAR, joint="bucket")
    # swing: 66 kN m at 350 bar and 11 rpm at 130 l/min, motor and gearbox as one displacement
    swing = section("swing", kind="motor", area_a=1.9e-3, area_b=1.9e-3, volume_a=2e-3, volume_b=2e-3,
                           mass=1.0, damping=5e3, leakage=2e-12, flow_a=130 * LITRE_PER_MIN,
                           flow_b=130 * LITRE_PER_MIN, dp_out_a=60 * BAR, dp_out_b=60 * BAR, joint="swing",
                    port_relief=280 * BAR)
    linkage = LinkageParams(
        boom=JointParams(pin_a=2.4, pin_b=1.0, angle_offset=math.radians(-40.0) - _pin_angle(2.4, 1.0, 2.0),
                         angle_sign=1.0, length_min=2.0, link_length=5.7, link_mass=1800.0, link_com=0.45),
        arm=JointParams(pin_a=0.75, pin_b=2.6, angle_offset=math.radians(-20.0) + _pin_angle(0.75, 2.6, 2.0),
                        angle_sign=-1.0, length_min=2.0, link_length=2.9, link_mass=900.0, link_com=0.4),
        bucket=JointParams(pin_a=0.45, pin_b=1.9, angle_offset=math.radians(30.0) + _pin_angle(0.45, 1.9, 1.5),
                           angle_sign=-1.0, length_min=1.5, link_length=1.5, link_mass=750.0, link_com=0.5),
        foot_radius=0.5, swing_inertia=4e4, payload=1500.0)
    pump = PumpParams(kind="load-sensing", displacement=2.2e-4 / (2 * math.pi), speed=1800 * 2 * math.pi / 60,
                      margin=margin, cutoff=350 * BAR, swash_lag=0.01, gain=0.05, integral_time=0.1,
                      leakage=1e-12, volume=3e-3, relief=380 * BAR, relief_gain=2e-9)
    return MachineParams(functions=(boom, arm, bucket, swing), pump=pump, linkage=linkage)


def tractor() -> MachineParams:
    """A 100 kW tractor's four remote valves on a 60 l/min fixed gear pump with an unloading
    valve (20 bar above the highest load) and pre-compensated (flow-controlled) sections
    set to 15 bar: a front-loader lift (two 70/40 mm cylinders lifting 1.5 t), its tool
    tilt (two 60/30 mm), a hydraulic top link (80/45 mm) and a 25 cm^3/rev fan motor."""
    section = partial(FunctionParams, dp_rated=15 * BAR, compensation="pre", spool_lag=0.03, port_relief=200 * BAR)
    lift = section("lift", area_a=annulus(0.07, count=2), area_b=annulus(0.07, 0.04, count=2), stroke=0.6,
                          volume_a=1e-3, volume_b=1e-3, mass=1500.0 * 2.5 ** 2, damping=2e4, force=1500.0 * 9.81 * 2.5,
                          flow_a=40 * LITRE_PER_MIN, flow_b=30 * LITRE_PER_MIN, dp_out_a=60 * BAR,
                          dp_out_b=10 * BAR)
    tilt = section("tilt", area_a=annulus(0.06, count=2), area_b=annulus(0.06, 0.03, count=2), stroke=0.45,
                          volume_a=6e-4, volume_b=6e-4, mass=400.0, damping=1e4, force=8e3,
                          flow_a=30 * LITRE_PER_MIN, flow_b=30 * LITRE_PER_MIN, dp_out_a=20 * BAR,
                          dp_out_b=20 * BAR)
    top_link = section("top_link", area_a=annulus(0.08), area_b=annulus(0.08, 0.045), stroke=0.25,
                              volume_a=4e-4, volume_b=4e-4, mass=300.0, damping=1e4, force=2e4,
                              flow_a=20 * LITRE_PER_MIN, flow_b=20 * LITRE_PER_MIN, dp_out_a=10 * BAR,
                              dp_out_b=10 * BAR)
    fan = section("fan", kind="motor", area_a=25e-6 / (2 * math.pi), area_b=25e-6 / (2 * math.pi),
                         volume_a=5e-4, volume_b=5e-4, mass=0.05, damping=0.02, leakage=1e-12,
                         flow_a=35 * LITRE_PER_MIN, flow_b=35 * LITRE_PER_MIN, dp_out_a=5 * BAR, dp_out_b=5 * BAR,
                         )
    pump = PumpParams(kind="fixed", displacement=2.8e-5 / (2 * math.pi), speed=2150 * 2 * math.pi / 60,
                      margin=20 * BAR, leakage=1e-12, volume=1.5e-3, relief=210 * BAR, relief_gain=2e-9,
                      unload_gain=1e-8, cutoff=210 * BAR)
    return MachineParams(functions=(lift, tilt, top_link, fan), pump=pump)


def _pin_angle(pin_a: float, pin_b: float, length: float) -> float:
    """Angle at the joint between two pins ``pin_a``, ``pin_b`` [m] from it and ``length`` [m] apart [rad]."""
    return math.acos((pin_a * pin_a + pin_b * pin_b - length * length) / (2.0 * pin_a * pin_b))


PRESETS = {"excavator": excavator, "tractor": tractor}


def preset(name: str) -> MachineParams:
    """The machine preset ``name`` (:data:`PRESETS`)."""
    if name not in PRESETS:
        raise ConfigError(f"no machine preset {name!r}; presets are {', '.join(PRESETS)}")
    return PRESETS[name]()
