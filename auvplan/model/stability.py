r"""The grid a vehicle needs: the fastest mode of its dynamics and Heun's stability bound.

Heun's scheme applied to a linear mode :math:`\dot y = -\lambda y` multiplies y by
:math:`R(-h\lambda) = 1 - h\lambda + (h\lambda)^2/2` per step, and :math:`|R| \le 1`
only for :math:`0 \le h\lambda \le 2` (docs/model.md, "Stability of the scheme").
On a grid that breaks this for the vehicle's fastest mode the discrete dynamics grow
where the real ones decay, and the optimiser may exploit the growth: the NLP is then
not an approximation of the vehicle at all.

The fastest mode is taken from the damping and the mass matrix (rigid body and added
mass). Linear damping contributes :math:`|X_u|`; quadratic damping
:math:`X_{u|u|}\,|u|\,u` has the derivative :math:`2 |X_{u|u|}|\,|u|`, so it is
linearised at the largest speed s_i the degree of freedom can have: its steady speed
at full thrust (:math:`|X_u| s + |X_{u|u|}| s^2 = F`), or a larger boundary speed.
The rates are the generalised eigenvalues of

.. math::

    D_{\mathrm{eff}}\, v = \lambda M v, \qquad
    D_{\mathrm{eff}} = \operatorname{diag}(|d_{1,i}| + 2 |d_{2,i}| s_i),

real and positive (M and D_eff symmetric positive semi-definite). Coriolis and
restoring terms add slow, nearly neutral modes (on the shipped vehicles an order of
magnitude slower than the damping's), which the scheme follows on any grid that
resolves the damping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Heun's stability interval on the negative real axis: h lambda <= 2.
HEUN_BOUND = 2.0
#: Default fraction of :data:`HEUN_BOUND` a grid may use (h lambda <= 1.5).
DEFAULT_MARGIN = 0.75


@dataclass(frozen=True)
class Stiffness:
    """The fastest mode of a vehicle on a mission.

    Attributes
    ----------
    rate : float
        |lambda_max|, 1/s: the largest generalised eigenvalue of (D_eff, M).
    rate_at_rest : float
        The same with the quadratic damping left out (linear damping only).
    speeds : ndarray, shape (6,)
        s_i at which the quadratic damping was linearised (m/s, rad/s).
    """

    rate: float
    rate_at_rest: float
    speeds: np.ndarray

    def max_step(self, margin: float = DEFAULT_MARGIN) -> float:
        """The largest h with h |lambda_max| <= margin * 2, s."""
        return math.inf if self.rate == 0 else margin * HEUN_BOUND / self.rate

    def step_ratio(self, T: float, N: int) -> float:
        """h |lambda_max| / 2 of the grid T / N: at most 1 on a stable grid."""
        return (T / N) * self.rate / HEUN_BOUND

    def min_nodes(self, T: float, margin: float = DEFAULT_MARGIN) -> int:
        """The smallest N whose step T / N keeps h |lambda_max| <= margin * 2."""
        return max(2, int(math.ceil(T / self.max_step(margin) - 1e-9)))


def steady_speed(F, d1, d2) -> np.ndarray:
    """The speed s >= 0 at which a force F balances the damping, elementwise:
    ``|d1| s + |d2| s^2 = max(F, 0)``; ``inf`` where there is no damping.

    Parameters
    ----------
    F, d1, d2 : array_like
        Force or moment (N, N m) and the linear and quadratic coefficients.

    Returns
    -------
    ndarray
        m/s or rad/s, the broadcast shape of the arguments.
    """
    F = np.maximum(np.asarray(F, float), 0.0)
    c1, c2 = np.abs(np.asarray(d1, float)), np.abs(np.asarray(d2, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        quad = (-c1 + np.sqrt(c1 * c1 + 4 * c2 * F)) / (2 * c2)
        lin = np.where(c1 > 0, F / c1, np.inf)
    return np.where(c2 > 0, quad, lin)


def steady_speeds(problem) -> np.ndarray:
    """Per degree of freedom, the speed at which full thrust balances the damping
    (:func:`steady_speed` with F the larger of the two thrust bounds in absolute value).

    Returns
    -------
    ndarray, shape (6,)
        m/s for (u, v, w), rad/s for (p, q, r).
    """
    v = problem.model.vehicle
    lo, hi = problem.body_thrust_range
    F = np.maximum(np.abs(hi), np.abs(lo))
    return steady_speed(F, v.damping_linear, v.damping_quadratic)


def stiffness(problem) -> Stiffness:
    """The fastest mode of the vehicle of ``problem`` (module docstring).

    Parameters
    ----------
    problem : Problem
        Its vehicle, thrust bounds and boundary states (a moving boundary may be
        faster than the steady speeds).

    Returns
    -------
    Stiffness
    """
    v = problem.model.vehicle
    M = problem.model.M
    c1 = np.abs(np.asarray(v.damping_linear, float))
    c2 = np.abs(np.asarray(v.damping_quadratic, float))
    speeds = np.maximum(steady_speeds(problem),
                        np.maximum(np.abs(problem.chi0[6:12]), np.abs(problem.chiT[6:12])))
    quad = np.where(c2 > 0, 2.0 * c2 * np.where(np.isfinite(speeds), speeds, 0.0), 0.0)

    # the largest lambda of D x = lambda M x: with M = L L^T, of L^-1 D L^-T (LAPACK's
    # sygv does the same; numpy's, so that planning an NLP does not import SciPy)
    L_inv = np.linalg.inv(np.linalg.cholesky(0.5 * (M + M.T)))

    def largest(d):
        A = L_inv @ np.diag(d) @ L_inv.T
        return float(max(np.linalg.eigvalsh(0.5 * (A + A.T)).max(), 0.0))

    # a thruster lag u' = (c - u) / T_c is a mode of rate 1 / T_c (docs/model.md s. 2b)
    tc = np.asarray(v.time_constant if v.time_constant is not None else np.zeros(1), float)
    lag = float(1.0 / tc[tc > 0].min()) if np.any(tc > 0) else 0.0
    return Stiffness(rate=max(largest(c1 + quad), lag), rate_at_rest=max(largest(c1), lag),
                     speeds=speeds)
