"""The excavator's planar linkage: boom, arm and bucket turned by their cylinders, gravity
on every link, the superstructure's inertia about the swing axis.

Quasi-static in the coupling: each cylinder sees the gravity torque and the inertia of
everything outboard of its joint through its moment arm, so that the boom's load depends
on where the arm and bucket are; the off-diagonal inertia and the velocity-squared terms
of the linkage are left out (small at the joint speeds of a digging cycle, < 1 rad/s).
"""
from __future__ import annotations

import math

import numpy as np

from hydrahil.jit import jitable, larger, smaller
from hydrahil.plants.machine import layout as L


@jitable
def joint_angle(x: float, values: np.ndarray, joint: int) -> tuple[float, float]:
    """``(angle, dangle/dx)`` of ``joint`` (0 boom, 1 arm, 2 bucket) at piston position ``x`` [m]:
    the angle [rad] relative to the link before (the boom's to the horizontal), its rate per metre
    of piston travel [rad/m]."""
    base = L.LINKAGE + joint * L.JOINT_SIZE
    a, b = values[base + L.PIN_A], values[base + L.PIN_B]
    length = values[base + L.LENGTH_MIN] + x
    cos_phi = smaller(larger((a * a + b * b - length * length) / (2.0 * a * b), -1.0), 1.0)
    sin_phi = larger(math.sqrt(1.0 - cos_phi * cos_phi), 1e-6)
    sign = values[base + L.ANGLE_SIGN]
    return values[base + L.ANGLE_OFFSET] + sign * math.acos(cos_phi), sign * length / (a * b * sin_phi)


@jitable
def linkage_loads(x_boom: float, x_arm: float, x_bucket: float, values: np.ndarray
                  ) -> tuple[float, float, float, float, float, float, float]:
    """Gravity and inertia of the linkage as its cylinders and the swing motor see them.

    Returns ``(f_boom, m_boom, f_arm, m_arm, f_bucket, m_bucket, j_swing)``: the gravity
    force along each cylinder [N] (positive extends it), the mass it moves [kg]
    (inertia about its joint over the squared moment arm), and the inertia about the swing
    axis [kg m^2].
    """
    g = values[L.GRAVITY]
    th1, r1 = joint_angle(x_boom, values, 0)
    th2, r2 = joint_angle(x_arm, values, 1)
    th3, r3 = joint_angle(x_bucket, values, 2)
    a1, a2, a3 = th1, th1 + th2, th1 + th2 + th3
    boom, arm, bucket = L.LINKAGE, L.LINKAGE + L.JOINT_SIZE, L.LINKAGE + 2 * L.JOINT_SIZE
    # joints, centres of mass and the bucket tip in the vertical plane [m], from the swing axis
    j1x, j1y = values[L.LINKAGE + L.FOOT_RADIUS], 0.0
    l1, l2, l3 = values[boom + L.LINK_LENGTH], values[arm + L.LINK_LENGTH], values[bucket + L.LINK_LENGTH]
    j2x, j2y = j1x + l1 * math.cos(a1), j1y + l1 * math.sin(a1)
    j3x, j3y = j2x + l2 * math.cos(a2), j2y + l2 * math.sin(a2)
    tipx, tipy = j3x + l3 * math.cos(a3), j3y + l3 * math.sin(a3)
    c1, c2, c3 = values[boom + L.LINK_COM], values[arm + L.LINK_COM], values[bucket + L.LINK_COM]
    m1, m2, m3 = values[boom + L.LINK_MASS], values[arm + L.LINK_MASS], values[bucket + L.LINK_MASS]
    mp = values[L.LINKAGE + L.PAYLOAD]
    g1x, g1y = j1x + c1 * l1 * math.cos(a1), j1y + c1 * l1 * math.sin(a1)
    g2x, g2y = j2x + c2 * l2 * math.cos(a2), j2y + c2 * l2 * math.sin(a2)
    g3x, g3y = j3x + c3 * l3 * math.cos(a3), j3y + c3 * l3 * math.sin(a3)
    # gravity torque [N m] (counter-clockwise positive) and inertia [kg m^2] about each joint
    t3 = -g * (m3 * (g3x - j3x) + mp * (tipx - j3x))
    i3 = m3 * ((g3x - j3x) ** 2 + (g3y - j3y) ** 2) + mp * ((tipx - j3x) ** 2 + (tipy - j3y) ** 2)
    t2 = -g * (m2 * (g2x - j2x) + m3 * (g3x - j2x) + mp * (tipx - j2x))
    i2 = (m2 * ((g2x - j2x) ** 2 + (g2y - j2y) ** 2) + m3 * ((g3x - j2x) ** 2 + (g3y - j2y) ** 2)
          + mp * ((tipx - j2x) ** 2 + (tipy - j2y) ** 2))
    t1 = -g * (m1 * (g1x - j1x) + m2 * (g2x - j1x) + m3 * (g3x - j1x) + mp * (tipx - j1x))
    i1 = (m1 * ((g1x - j1x) ** 2 + (g1y - j1y) ** 2) + m2 * ((g2x - j1x) ** 2 + (g2y - j1y) ** 2)
          + m3 * ((g3x - j1x) ** 2 + (g3y - j1y) ** 2) + mp * ((tipx - j1x) ** 2 + (tipy - j1y) ** 2))
    swing = values[L.LINKAGE + L.SWING_INERTIA] + m1 * g1x * g1x + m2 * g2x * g2x + m3 * g3x * g3x + mp * tipx * tipx
    return t1 * r1, i1 * r1 * r1, t2 * r2, i2 * r2 * r2, t3 * r3, i3 * r3 * r3, swing


def joint_angles(x_boom: float, x_arm: float, x_bucket: float, values: np.ndarray) -> tuple[float, float, float]:
    """The boom's angle to the horizontal and the arm's and bucket's to the link before [rad]."""
    return (joint_angle(x_boom, values, 0)[0], joint_angle(x_arm, values, 1)[0], joint_angle(x_bucket, values, 2)[0])
