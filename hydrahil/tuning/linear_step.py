"""Step response of linear continuous loops in modal form: errors and ITSE in closed form.

For ``z' = A z + b r`` with a step ``r = step`` from ``z = 0`` and the error
``e = step - c z``: with ``A = V diag(lam) V^-1`` the error is ``e(t) = sum_i a_i exp(lam_i t)``
and

    int_0^T t e(t)^2 dt = sum_ij a_i a_j F(lam_i + lam_j),
    F(mu) = (exp(mu T) (mu T - 1) + 1) / mu^2        (T^2 / 2 for mu = 0)

which holds for unstable loops too (the 10-s ITSE of a slowly growing mode is
finite). Stacks of loops (one per grid point) are handled at once.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def _modes(a: np.ndarray, b: np.ndarray, c: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues ``lam`` (n, m) and error amplitudes ``a_i`` (n, m) of each loop."""
    a = np.asarray(a, dtype=float)
    lam, vec = np.linalg.eig(a)
    rhs = np.broadcast_to(np.asarray(b, dtype=float) * step, a.shape[:-1])[..., None]
    z_end = -np.linalg.solve(a, rhs)[..., 0]                                # equilibrium
    coef = np.linalg.solve(vec, -z_end[..., None].astype(complex))[..., 0]
    return lam, -(np.asarray(c) @ vec) * coef                               # e = step - c z


def step_errors(a: np.ndarray, b: np.ndarray, c: np.ndarray, step: float, t: ArrayLike) -> np.ndarray:
    """Error ``e(t)`` of each loop at the times ``t`` [s], shape ``(n, len(t))`` [unit].

    Parameters as :func:`step_itse`.
    """
    lam, amp = _modes(a, b, c, step)
    t = np.asarray(t, dtype=float)
    with np.errstate(over="ignore", under="ignore"):
        return np.einsum("ni,nik->nk", amp, np.exp(lam[:, :, None] * t[None, None, :])).real


def step_itse(a: np.ndarray, b: np.ndarray, c: np.ndarray, step: float, horizon: float) -> np.ndarray:
    """``int_0^horizon t e^2 dt`` for each loop of a stack [unit^2 s^2].

    Parameters
    ----------
    a : ndarray, shape (n, m, m)
        Closed-loop state matrices [1/s].
    b : ndarray, shape (m,)
        Reference input vector (same for every loop).
    c : ndarray, shape (m,)
        Output row; the output tends to the reference in a stable loop.
    step : float
        Reference step [unit].
    horizon : float
        Upper limit of the integral [s].
    """
    lam, amp = _modes(a, b, c, step)
    mu = lam[:, :, None] + lam[:, None, :]
    small = np.abs(mu * horizon) < 1e-8
    safe = np.where(small, 1.0, mu)
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        f = np.where(small, horizon ** 2 / 2.0,
                     (np.exp(safe * horizon) * (safe * horizon - 1.0) + 1.0) / safe ** 2)
    return np.einsum("ni,nj,nij->n", amp, amp, f).real
