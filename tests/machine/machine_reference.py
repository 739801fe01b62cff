"""The machine's equations written again from docs/machine.md, apart from the package's
right-hand side: plain floats on the parameter dataclasses, the linkage's loads from its
potential and kinetic energy by central differences instead of moment arms."""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

PUMP_STATES, FUNCTION_STATES = 3, 5


def root(dp, lam):
    """Laminar-regularised signed square root of a drop [sqrt(Pa)]."""
    return dp / (dp * dp + lam * lam) ** 0.25


def smoothstep(r):
    """0 at r <= 0, 1 at r >= 1, 3 r^2 - 2 r^3 between (slope 0 at both ends)."""
    r = min(max(r, 0.0), 1.0)
    return r * r * (3 - 2 * r)


def points(machine, x_boom, x_arm, x_bucket):
    """``(x, y, mass)`` of the centres of mass of boom, arm, bucket and of the payload in the
    vertical plane [m, m, kg], from the swing axis."""
    link = machine.linkage
    jx, jy, absolute = link.foot_radius, 0.0, 0.0
    out = []
    for joint, x in ((link.boom, x_boom), (link.arm, x_arm), (link.bucket, x_bucket)):
        length = joint.length_min + x
        phi = math.acos((joint.pin_a ** 2 + joint.pin_b ** 2 - length ** 2) / (2 * joint.pin_a * joint.pin_b))
        absolute += joint.angle_offset + joint.angle_sign * phi
        c, s = math.cos(absolute), math.sin(absolute)
        out.append((jx + joint.link_com * joint.link_length * c, jy + joint.link_com * joint.link_length * s,
                    joint.link_mass))
        jx, jy = jx + joint.link_length * c, jy + joint.link_length * s
    out.append((jx, jy, link.payload))
    return out


def linkage_terms(machine, xs, h=1e-6):
    """Per cylinder role: gravity force along the piston -dU/dx [N] (U the potential energy) and
    the moved mass sum m |dr/dx|^2 [kg] (twice the kinetic energy at unit piston speed); the
    swing's inertia [kg m^2]."""
    forces, masses = [], []
    for j in range(3):
        up, down = list(xs), list(xs)
        up[j] += h
        down[j] -= h
        above, below = points(machine, *up), points(machine, *down)
        forces.append(-machine.g * sum(m * (a[1] - b[1]) for a, b, m in
                                       ((a, b, a[2]) for a, b in zip(above, below, strict=True))) / (2 * h))
        masses.append(sum(a[2] * ((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) for a, b in
                          zip(above, below, strict=True)) / (4 * h * h))
    swing = machine.linkage.swing_inertia + sum(m * x * x for x, _, m in points(machine, *xs))
    return forces, masses, swing


def rhs(t, y, u, machine):
    """Rates of the state ``y`` with section commands ``u`` (fractions) held."""
    pump = machine.pump
    lam, beta = machine.dp_lam, machine.beta
    ps, eps, integral = y[0], y[1], y[2]
    dy = np.zeros_like(y)
    spools = []
    for i, f in enumerate(machine.functions):
        target = min(max(u[i], -1.0), 1.0)
        at = PUMP_STATES + i * FUNCTION_STATES
        if f.spool_lag > 0:
            spools.append(y[at + 4])
            dy[at + 4] = (target - y[at + 4]) / f.spool_lag
        else:
            spools.append(target)
    loads = [y[PUMP_STATES + i * FUNCTION_STATES + (2 if s >= 0 else 3)] for i, s in enumerate(spools)]
    p_ls = max([0.0] + [smoothstep(abs(s) / machine.ls_threshold) * p for p, s in zip(loads, spools, strict=True)])
    roles = {f.joint: i for i, f in enumerate(machine.functions) if f.joint}
    if machine.linkage is not None:
        xs = [y[PUMP_STATES + roles[r] * FUNCTION_STATES] for r in ("boom", "arm", "bucket")]
        forces, masses, swing = linkage_terms(machine, xs)
    drawn = 0.0
    for i, f in enumerate(machine.functions):
        at = PUMP_STATES + i * FUNCTION_STATES
        x, v, pa, pb = y[at:at + 4]
        s = spools[i]
        if f.compensation == "post":
            drop = min(max(ps - p_ls, 0.0), max(ps - loads[i], 0.0))
        else:
            drop = min(f.dp_rated, max(ps - loads[i], 0.0))
        inflow = (f.flow_a if s >= 0 else f.flow_b) * abs(s) * root(drop, lam) / root(f.dp_rated, lam)
        if s >= 0:
            qa = inflow
            qb = -f.flow_a * f.area_b / f.area_a / math.sqrt(f.dp_out_b) * s * root(pb, lam)
        else:
            qb = inflow
            qa = f.flow_b * f.area_a / f.area_b / math.sqrt(f.dp_out_a) * s * root(pa, lam)
        drawn += inflow
        va, vb = f.volume_a, f.volume_b
        if not f.is_motor:
            va += f.area_a * x
            vb += f.area_b * (f.stroke - x)
        leak = f.leakage * (pa - pb)
        valves_a = f.makeup_gain * max(-pa, 0.0) - f.port_relief_gain * max(pa - f.port_relief, 0.0)
        valves_b = f.makeup_gain * max(-pb, 0.0) - f.port_relief_gain * max(pb - f.port_relief, 0.0)
        mass, force = f.mass, 0.0
        if f.joint == "swing":
            mass += swing
        elif f.joint:
            j = ("boom", "arm", "bucket").index(f.joint)
            mass += masses[j]
            force = forces[j]
        dy[at] = v
        dy[at + 1] = (f.area_a * pa - f.area_b * pb - f.damping * v - f.force + force) / mass
        dy[at + 2] = beta / va * (qa - f.area_a * v - leak + valves_a)
        dy[at + 3] = beta / vb * (qb + f.area_b * v + leak + valves_b)
    out = pump.relief_gain * max(ps - pump.relief, 0.0)
    if pump.kind == "load-sensing":
        error = min(p_ls + pump.margin, pump.cutoff) - ps
        raw = integral + pump.gain * error / pump.margin
        wind = error / (pump.margin * pump.integral_time)
        dy[2] = 0.0 if (raw >= 1 and wind > 0) or (raw <= 0 and wind < 0) else wind
        dy[1] = (min(max(raw, 0.0), 1.0) - eps) / pump.swash_lag
    else:
        out += pump.unload_gain * max(ps - p_ls - pump.margin, 0.0)
    dy[0] = beta / pump.volume * (eps * pump.max_flow - pump.leakage * ps - drawn - out)
    return dy


def jacobian(t, y, u, machine):
    """Forward differences of :func:`rhs` with fixed steps (1e-7 relative, at least 1e-9 m or 1 Pa): the
    Newton iterations' matrix (scipy's adaptive differences overflow on the columns of frozen states)."""
    base = rhs(t, y, u, machine)
    jac = np.empty((len(y), len(y)))
    floor = np.full(len(y), 1e-9)
    floor[0] = 1.0
    for i in range(len(machine.functions)):
        floor[PUMP_STATES + i * FUNCTION_STATES + 2: PUMP_STATES + i * FUNCTION_STATES + 4] = 1.0
    for j in range(len(y)):
        step = max(1e-7 * abs(y[j]), floor[j])
        shifted = y.copy()
        shifted[j] += step
        jac[:, j] = (rhs(t, shifted, u, machine) - base) / step
    return jac


def radau_run(machine, state, commands, dt):
    """States after each held interval of ``dt`` [s] (``commands[k]`` the fractions held in interval k):
    Radau, rtol 1e-9, atol 1e-9 m (m/s, rad) and 1e-2 Pa; no end stops (runs stay inside the strokes)."""
    atol = np.full(len(state), 1e-9)
    atol[0] = 1e-2
    for i in range(len(machine.functions)):
        atol[PUMP_STATES + i * FUNCTION_STATES + 2: PUMP_STATES + i * FUNCTION_STATES + 4] = 1e-2
    states = [np.asarray(state, dtype=float)]
    for u in commands:
        sol = solve_ivp(rhs, (0.0, dt), states[-1], method="Radau", rtol=1e-9, atol=atol, args=(u, machine),
                        jac=jacobian)
        y = sol.y[:, -1].copy()
        for i, f in enumerate(machine.functions):
            at = PUMP_STATES + i * FUNCTION_STATES
            if f.spool_lag == 0:
                y[at + 4] = min(max(u[i], -1.0), 1.0)
        states.append(y)
    return np.array(states)
