"""Independent re-integration of a stored plan (Dymos' habit: re-simulate every optimum).

The stored control is flown with DOP853 from the stored initial state, and the state
reached at the final time is compared with the target. For an STPP plan this checks
the shooting (errors ~1e-9 or better); for an NLP control it measures the error of
Heun's scheme on that grid.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .config import load_mission_text
from .problem import Problem

#: Default acceptance of ``auvplan verify``, max |chi(T) - chi_T| (m, rad, m/s, rad/s).
DEFAULT_TOLERANCE = {"stpp": 1e-6, "nlp": 1e-2}


@dataclass
class Verification:
    """Outcome of a re-integration.

    Attributes
    ----------
    terminal_error : float
        max |chi(T) - chi_T| over the 12 components.
    position_error : float
        |(x, y, z)(T) - target|, m.
    attitude_error : float
        max |(phi, theta, psi)(T) - target|, rad.
    final_state : ndarray, shape (12,)
    """

    terminal_error: float
    position_error: float
    attitude_error: float
    final_state: np.ndarray


def fly(problem: Problem, segments, chi0=None, rtol=1e-11, atol=1e-12):
    """Integrate chi' = f + G tau over (duration, tau_start, tau_end) segments.

    The thrust moves linearly from tau_start to tau_end over each segment (constant
    when they are equal). Returns the final state, shape (12,).
    """
    rhs = problem.model.rhs_array
    x = np.array(problem.chi0 if chi0 is None else chi0, float)
    for dur, ua, ub in segments:
        if dur <= 0:
            continue
        ua, ub = np.asarray(ua, float), np.asarray(ub, float)
        if np.array_equal(ua, ub):
            fun = (lambda t, y, u=ua: rhs(y, u))
        else:
            fun = (lambda t, y, ua=ua, ub=ub, d=dur: rhs(y, ua + (t / d) * (ub - ua)))
        sol = solve_ivp(fun, (0.0, dur), x, method="DOP853", rtol=rtol, atol=atol)
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
            return np.full(12, np.nan)
        x = sol.y[:, -1]
    return x


def plan_segments(result):
    """The control of a result as (duration, tau_start, tau_end) segments."""
    if result.method == "nlp":
        dt = np.diff(result.time)
        return [(d, u, u) for d, u in zip(dt, result.control)]
    segs = []
    n = len(result.durations)
    for i in range(n):
        segs.append((float(result.durations[i]), result.thrusts[i], result.thrusts[i]))
        if result.ramp > 0 and i < n - 1:
            segs.append((float(result.ramp), result.thrusts[i], result.thrusts[i + 1]))
    return segs


def verify(result, problem: Problem | None = None) -> Verification:
    """Re-integrate the stored control of ``result`` and measure the terminal error."""
    if problem is None:
        problem = Problem.from_mission(load_mission_text(result.mission_yaml))
    chi0 = result.state[0] if len(result.state) else problem.chi0
    xf = fly(problem, plan_segments(result), chi0)
    err = np.abs(xf - problem.chiT)
    return Verification(terminal_error=float(np.max(err)),
                        position_error=float(np.linalg.norm(xf[:3] - problem.chiT[:3])),
                        attitude_error=float(np.max(err[3:6])), final_state=xf)
