r"""The feedback that holds a plan: a time-varying LQR along its re-flight
(docs/methods.md, "Tracking").

The plan (an NLP or STPP result) is flown once more with DOP853 on a uniform grid of
``tracking.points`` times; along it the dynamics are linearised,
:math:`A(t) = \partial f / \partial x`, :math:`B(t) = \partial f / \partial u` (CasADi,
from the one physics, current and thruster lag included), and the Riccati equation

.. math::

    -\dot P = A^T P + P A - P B R^{-1} B^T P + Q, \qquad P(T) = Q_f,

is integrated backward with SciPy's DOP853. The gains are
:math:`K(t) = R^{-1} B(t)^T P(t)`, and the vessel applies

.. math::

    u = \mathrm{sat}\big(u_{ref}(t) + K(t)\,(x_{ref}(t) - x)\big)

within its thrust bounds (the vehicle's, not the plan's: a plan made with a
``thrust_reserve`` leaves the feedback that room). Q, R and Q_f follow Bryson's rule
from the mission's ``tracking`` section (:class:`~auvplan.config.settings.TrackingSettings`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp

from auvplan.model.problem import Problem
from auvplan.numerics.flight import command_at, states_at


class Tracker(NamedTuple):
    """A plan's reference and its feedback gains on a uniform grid.

    Attributes
    ----------
    time : ndarray, shape (M,)
        s, from 0 to the plan's T.
    gains : ndarray, shape (M, n_u, n_x)
        K(t_k) (n_x = 12, or 12 + n_u with a thruster lag).
    state : ndarray, shape (M, n_x)
        x_ref(t_k), the plan re-flown.
    control : ndarray, shape (M, n_u)
        u_ref(t_k), the plan's command (at a switching time: the one after it).
    lower, upper : ndarray, shape (n_u,)
        The vehicle's thrust bounds, where the feedback saturates.
    slope : ndarray, shape (M - 1, 2, n_x)
        x_ref' at the two ends of each interval (f of the plan's state and command on
        that interval), for the cubic Hermite interpolation of the reference.
    """

    time: np.ndarray
    gains: np.ndarray
    state: np.ndarray
    control: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    slope: np.ndarray

    def at(self, t: float) -> tuple:
        """(x_ref, u_ref, K) at time t: the reference by cubic Hermite interpolation
        between grid points (an error of order h^4, which the feedback's large gains
        would otherwise amplify), K linear, the control held from its grid point.
        """
        k = int(np.clip(np.searchsorted(self.time, t, side="right") - 1, 0,
                        len(self.time) - 2))
        h = self.time[k + 1] - self.time[k]
        w = min(max((t - self.time[k]) / h, 0.0), 1.0)
        h00, h10 = 2 * w ** 3 - 3 * w ** 2 + 1, w ** 3 - 2 * w ** 2 + w
        h01, h11 = -2 * w ** 3 + 3 * w ** 2, w ** 3 - w ** 2
        x = (h00 * self.state[k] + h10 * h * self.slope[k, 0]
             + h01 * self.state[k + 1] + h11 * h * self.slope[k, 1])
        K = (1 - w) * self.gains[k] + w * self.gains[k + 1]
        return x, self.control[k], K

    def unsaturated(self, t: float, x, u_ref=None) -> np.ndarray:
        """u_ref(t) + K(t) (x_ref(t) - x) before the bounds, shape (n_u,) or (n_u, K)
        for states (n_x, K). ``u_ref``: the plan's command at t, exact (else the one
        held on the grid, whose switches may lag the plan's by a grid step).
        """
        x_ref, held, K = self.at(t)
        u_ref = held if u_ref is None else np.asarray(u_ref, float)
        x = np.asarray(x, float)
        dx = (x_ref[:, None] - x) if x.ndim == 2 else x_ref - x
        return (u_ref[:, None] if x.ndim == 2 else u_ref) + K @ dx

    def command(self, t: float, x, u_ref=None) -> np.ndarray:
        """The saturated feedback command u(t, x), shape (n_u,) or (n_u, K) for
        states (n_x, K) (``u_ref`` as for :meth:`unsaturated`).
        """
        u = self.unsaturated(t, x, u_ref)
        lo = self.lower[:, None] if u.ndim == 2 else self.lower
        hi = self.upper[:, None] if u.ndim == 2 else self.upper
        return np.clip(u, lo, hi)


def weights(problem: Problem, settings) -> tuple:
    """(Q (n_x, n_x), R (n_u, n_u), Q_f) by Bryson's rule (module docstring): states by
    the accepted deviations of ``settings``, a lagged thrust by its half range; the
    feedback's thrust by ``settings.thrust`` times each control's range.
    """
    nx, nu = len(problem.chi0), len(problem.tau_min)
    half = 0.5 * (np.asarray(problem.model.vehicle.thrust_max, float)
                  - np.asarray(problem.model.vehicle.thrust_min, float))
    delta = np.concatenate([np.full(3, settings.position), np.full(3, settings.attitude),
                            np.full(3, settings.velocity), np.full(3, settings.rate),
                            half[:problem.model.n_lag],
                            # the clock cannot stray: any weight; 1 s
                            np.ones(nx - 12 - problem.model.n_lag)])
    Q = np.diag(1.0 / delta ** 2)
    R = np.diag(1.0 / (settings.thrust * 2.0 * half[:nu]) ** 2)
    return Q, R, settings.terminal * Q


def _reference(problem, result, points: int) -> tuple:
    """The plan flown once more, sampled on ``points`` uniform times: (t, x, u)."""
    segments = result.segments()
    T = float(sum(d for d, _, _ in segments))
    t = np.linspace(0.0, T, points)
    # dense output at least as fine as the grid (a coarser sampling, interpolated
    # linearly, put an error of order 1e-4 m into the reference)
    x = states_at(problem.model.rhs_array, segments, problem.chi0, t, samples=points)
    return t, x, command_at(segments, t)


def lqr(result, problem: Problem | None = None, settings=None) -> Tracker:
    """The time-varying LQR of a plan (module docstring).

    Parameters
    ----------
    result : NlpResult or StppResult
        A converged plan; its mission gives the vehicle, the current and the lag.
    problem : Problem, optional
        Defaults to the result's mission's.
    settings : TrackingSettings, optional
        Defaults to the mission's ``tracking``.

    Returns
    -------
    Tracker
    """
    import casadi as ca

    mission = result.mission
    problem = problem or Problem.from_mission(mission)
    settings = settings or mission.tracking
    t, x_ref, u_ref = _reference(problem, result, settings.points)
    F = problem.model.casadi_rhs()
    nx, nu = F.size1_in(0), F.size1_in(1)
    xs, us, theta = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("theta", F.size1_in(2))
    f = F(xs, us, theta)
    AB = ca.Function("AB", [xs, us, theta], [ca.jacobian(f, xs), ca.jacobian(f, us)])
    # theta, the vehicle's numbers, is passed once and repeated by the map
    A_all, B_all = AB.map(len(t))(x_ref.T, u_ref.T, problem.model.parameters)
    A_all = np.asarray(A_all).reshape(nx, len(t), nx).transpose(1, 0, 2)   # (M, nx, nx)
    B_all = np.asarray(B_all).reshape(nx, len(t), nu).transpose(1, 0, 2)   # (M, nx, nu)
    Q, R, Qf = weights(problem, settings)
    Rinv = np.linalg.inv(R)
    T = t[-1]

    def riccati(tau, p):  # tau = T - t: dP/dtau = A^T P + P A - P B R^-1 B^T P + Q
        time = T - tau
        k = int(np.clip(np.searchsorted(t, time, side="right") - 1, 0, len(t) - 2))
        w = (time - t[k]) / (t[k + 1] - t[k])
        A = (1 - w) * A_all[k] + w * A_all[k + 1]
        B = (1 - w) * B_all[k] + w * B_all[k + 1]
        P = p.reshape(nx, nx)
        PB = P @ B
        dP = A.T @ P + P @ A - PB @ Rinv @ PB.T + Q
        return (0.5 * (dP + dP.T)).ravel()

    sol = solve_ivp(riccati, (0.0, T), Qf.ravel(), method="DOP853", rtol=1e-8, atol=1e-8,
                    t_eval=(T - t)[::-1], max_step=(t[1] - t[0]) * 4)
    if not sol.success:
        raise ValueError(f"the Riccati equation could not be integrated: {sol.message}")
    P = sol.y.T[::-1].reshape(len(t), nx, nx)
    gains = np.einsum("ij,kxj,kxy->kiy", Rinv, B_all, P)   # R^-1 B^T P
    v = problem.model.vehicle
    # x_ref' at both ends of each interval, with the command of that interval (a
    # switch inside an interval leaves its cubic slightly off there, as linear would)
    f = problem.model.rhs_array
    slope = np.stack([f(x_ref[:-1].T, u_ref[:-1].T).T, f(x_ref[1:].T, u_ref[:-1].T).T],
                     axis=1)
    return Tracker(t, gains, x_ref, u_ref, np.asarray(v.thrust_min, float),
                   np.asarray(v.thrust_max, float), slope)
