"""Independent re-integration of a stored plan (Dymos' habit: re-simulate every optimum).

The stored control is flown with DOP853 from the stored initial state, and the state
reached at the final time is compared with the target. For an STPP plan this checks
the shooting (errors ~1e-9 or better); for an NLP control it measures the error of
Heun's scheme on that grid.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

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


def merge_segments(segments):
    """Drop empty segments and join consecutive ones with the same constant thrust."""
    out = []
    for dur, ua, ub in segments:
        if dur <= 0:
            continue
        ua, ub = np.asarray(ua, float), np.asarray(ub, float)
        if out and np.array_equal(ua, ub) and np.array_equal(out[-1][1], out[-1][2]) \
                and np.array_equal(out[-1][1], ua):
            out[-1] = (out[-1][0] + dur, ua, ub)
        else:
            out.append((dur, ua, ub))
    return out


class Flight(NamedTuple):
    """A re-flight sampled along its segments (:func:`fly_segments` with samples)."""

    time: np.ndarray      # (K,), s
    state: np.ndarray     # (K, n)
    control: np.ndarray   # (K, m)


def fly_segments(rhs, segments, y0, rtol=1e-11, atol=1e-12, samples: int = 0):
    """The one re-flight: integrate y' = rhs(y, tau) with DOP853 over (duration,
    tau_start, tau_end) segments, the thrust moving linearly over each (constant when
    the ends are equal).

    Parameters
    ----------
    rhs : callable
        ``rhs(y, tau) -> y'`` on arrays.
    segments : sequence of (float, array, array)
    y0 : ndarray
    samples : int
        0: return the final state only. Otherwise also ``samples + 1`` points per
        segment from the dense output; a junction time appears twice, with the control
        before and after it, so that jumps plot as jumps.

    Returns
    -------
    ndarray or Flight
        The final state (NaN if the integration failed), or with ``samples`` a
        :class:`Flight`, whose last state is that final state; None if it failed.
    """
    y = np.asarray(y0, float).copy()
    ts, xs, us = [], [], []
    t_start = 0.0
    for dur, ua, ub in merge_segments(segments):
        ua, ub = np.asarray(ua, float), np.asarray(ub, float)
        if np.array_equal(ua, ub):
            def fun(t, yy, u=ua):
                return rhs(yy, u)
        else:
            def fun(t, yy, ua=ua, ub=ub, d=dur):
                return rhs(yy, ua + (t / d) * (ub - ua))
        sol = solve_ivp(fun, (0.0, dur), y, method="DOP853", rtol=rtol, atol=atol,
                        dense_output=bool(samples))
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
            return None if samples else np.full_like(y, np.nan)
        if samples:
            tt = np.linspace(0.0, dur, samples + 1)
            ts.extend(t_start + tt)
            xs.extend(sol.sol(tt).T)
            xs[-len(tt)] = y                       # exactly the state handed over
            us.extend(ua + (tt[:, None] / dur) * (ub - ua))
        y = sol.y[:, -1]
        if samples:
            xs[-1] = y
        t_start += dur
    if not samples:
        return y
    if not ts:
        width = len(segments[0][1]) if len(segments) else 0
        return Flight(np.zeros(1), y[None, :].copy(), np.zeros((1, width)))
    return Flight(np.array(ts), np.array(xs), np.array(us))


def fly(model, segments, chi0, rtol=1e-11, atol=1e-12) -> np.ndarray:
    """The final state of a plan flown on a vehicle model (:func:`fly_segments`).

    Parameters
    ----------
    model : VehicleModel
        One vehicle, or a batch of K (:meth:`VehicleModel.batch`), flown in one
        integration of 12 K states.
    chi0 : ndarray, shape (12,)

    Returns
    -------
    ndarray, shape (12,), or (K, 12) for a batch
        NaN where the integration failed.
    """
    K = getattr(model, "size", None)
    shape = (12,) if K is None else (12, K)
    y = np.asarray(chi0, float)
    y = (y if K is None else np.repeat(y[:, None], K, axis=1)).ravel()

    def rhs(yy, u):
        return model.rhs_array(yy.reshape(shape), u).ravel()

    out = fly_segments(rhs, segments, y, rtol, atol)
    return out if K is None else out.reshape(shape).T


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
    xf = fly(problem.model, plan_segments(result), chi0)
    err = np.abs(xf - problem.chiT)
    return Verification(terminal_error=float(np.max(err)),
                        position_error=float(np.linalg.norm(xf[:3] - problem.chiT[:3])),
                        attitude_error=float(np.max(err[3:6])), final_state=xf)
