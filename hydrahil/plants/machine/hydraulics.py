"""The hydraulic elements of a machine on floats: valve sections with their compensators,
the LS signal network's choice, the pump's controller, relief and check valves.

Pressures are gauge [Pa] (tank at 0 Pa), flows [m^3/s].
"""
from __future__ import annotations

from hydrahil.jit import jitable, larger, smaller
from hydrahil.plants.valve_cylinder import orifice_root


@jitable
def metering_drop(ps: float, p_ls: float, p_load: float, dp_rated: float, post: bool) -> float:
    """Pressure drop across a section's metering edge [Pa].

    Pre-compensated: the compensator before the spool holds the drop at ``dp_rated`` while
    the pump pressure ``ps`` exceeds the section's load ``p_load`` by more, else it stands
    open and the drop is what the load leaves. Post-compensated (flow sharing): the
    compensators behind the spools hold every spool's outlet at the LS pressure ``p_ls``,
    so every section sees ``ps - p_ls``. Either way the load-holding check stops reverse flow.
    """
    open_drop = larger(ps - p_load, 0.0)
    if post:
        return smaller(larger(ps - p_ls, 0.0), open_drop)
    return smaller(dp_rated, open_drop)


@jitable
def section_flows(spool: float, ps: float, p_ls: float, pa: float, pb: float, flow_a: float, flow_b: float,
                  dp_rated: float, out_a: float, out_b: float, post: bool, dp_lam: float
                  ) -> tuple[float, float, float]:
    """``(q_supply, q_a, q_b)``: flow drawn from the pump and flows into ports A and B [m^3/s].

    ``spool`` in [-1, 1] (positive feeds A); the inflow is ``flow_a`` (``flow_b``) times the
    opening at the rated drop ``dp_rated`` [Pa]; the return port drains to tank through its
    meter-out edge ``out_a`` (``out_b``) [m^3/(s sqrt(Pa))] times the opening.
    """
    rated = orifice_root(dp_rated, dp_lam)
    if spool >= 0.0:
        q_in = flow_a * spool * orifice_root(metering_drop(ps, p_ls, pa, dp_rated, post), dp_lam) / rated
        return q_in, q_in, -out_b * spool * orifice_root(pb, dp_lam)
    q_in = -flow_b * spool * orifice_root(metering_drop(ps, p_ls, pb, dp_rated, post), dp_lam) / rated
    return q_in, out_a * spool * orifice_root(pa, dp_lam), q_in


@jitable
def load_pressure(spool: float, pa: float, pb: float) -> float:
    """Pressure of the port the section feeds [Pa]: what its shuttle valve passes to the LS network."""
    return pa if spool >= 0.0 else pb


@jitable
def ls_weight(spool: float, threshold: float) -> float:
    """Share [-] of its load pressure a section passes to the LS network at opening ``spool``: its LS
    port opens over the first ``threshold`` of the spool's travel, ``3 r^2 - 2 r^3`` of
    ``r = |spool| / threshold`` (slope 0 at both ends, so that no integrator step meets a jump), then 1."""
    opened = smaller(abs(spool) / threshold, 1.0)
    return opened * opened * (3.0 - 2.0 * opened)


@jitable
def above(p: float, setting: float, gain: float) -> float:
    """Flow of a relief or unloading valve [m^3/s]: ``gain`` times the pressure above ``setting``."""
    return gain * larger(p - setting, 0.0)


@jitable
def ls_controller(ps: float, p_ls: float, integral: float, margin: float, cutoff: float, gain: float,
                  integral_time: float) -> tuple[float, float, bool]:
    """``(eps_command, d_integral, saturated)`` of a load-sensing pump's PI controller.

    It holds ``ps`` at ``min(p_ls + margin, cutoff)`` [Pa]; the displacement command is
    clipped to [0, 1] and the integral stops while the command is clipped and the error
    would push it further (no wind-up). ``saturated``: at full displacement.
    """
    error = smaller(p_ls + margin, cutoff) - ps
    raw = integral + gain * error / margin
    command = smaller(larger(raw, 0.0), 1.0)
    rate = error / (margin * integral_time)
    if (raw >= 1.0 and rate > 0.0) or (raw <= 0.0 and rate < 0.0):
        rate = 0.0
    return command, rate, raw >= 1.0
