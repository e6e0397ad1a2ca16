"""Flying a control: the one re-flight of the package (DOP853 through the vehicle
model) and the dense check of the state limits on it.

Both methods (the NLP's flight error, the STPP plan's terminal error and path check),
``auvplan verify``, the robustness runs and the starts use these functions, so a plan
is judged by one integration wherever it is judged. A control is a list of
``(duration, tau_start, tau_end)`` segments, linear in between (a constant arc has
``tau_start == tau_end``; a result's :meth:`~auvplan.methods.result.Result.segments`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from auvplan.config.loader import STATE_NAMES
from auvplan.numerics.dop853 import IntegrationError, dop853_function

#: Default acceptance of ``auvplan verify``, max |chi(T) - chi_T| (m, rad, m/s, rad/s).
DEFAULT_TOLERANCE = {"stpp": 1e-6, "nlp": 1e-2}
#: Default acceptance of a state-limit violation on the dense re-flight (the state's
#: units). STPP enforces the limits at sample points of each arc, so between them a
#: plan may overshoot by a little (docs/methods.md, "State limits"); the NLP's nodes
#: obey them exactly and its re-flight strays by up to its flight error.
STATE_TOLERANCE = {"stpp": 1e-3, "nlp": 1e-2}
#: Points of the dense re-flight on which the limits are checked (at least two per
#: segment).
CHECK_POINTS = 4000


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


def fly_segments(rhs, segments, y0, rtol=1e-11, atol=1e-12, samples: int = 0,
                 integrate=None):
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
    integrate : callable, optional
        SciPy's DOP853 method stepped in C for the same right-hand side with the
        thrust as its parameter (:func:`compiled_flight`), used on the constant
        segments; ``rhs`` and SciPy's ``solve_ivp`` fly the ramps, and everything
        without it.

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
        tt = np.linspace(0.0, dur, samples + 1) if samples else None
        if integrate is not None and np.array_equal(ua, ub):
            try:
                run = integrate(ua, y, dur, rtol, atol, at=None if tt is None else tt[1:])
            except IntegrationError:
                return None if samples else np.full_like(y, np.nan)
            y_end, dense = run.y, (None if tt is None else
                                   np.vstack([y[None], run.samples]))
        else:
            if np.array_equal(ua, ub):
                def fun(t, yy, u=ua):
                    return rhs(yy, u)
            else:
                def fun(t, yy, ua=ua, ub=ub, d=dur):
                    return rhs(yy, ua + (t / d) * (ub - ua))
            from scipy.integrate import solve_ivp  # the ramps only (a slow import)

            sol = solve_ivp(fun, (0.0, dur), y, method="DOP853", rtol=rtol, atol=atol,
                            dense_output=bool(samples))
            if sol.status != 0:
                return None if samples else np.full_like(y, np.nan)
            y_end, dense = sol.y[:, -1], (None if tt is None else sol.sol(tt).T)
        if not np.all(np.isfinite(y_end)):
            return None if samples else np.full_like(y, np.nan)
        if samples:
            ts.extend(t_start + tt)
            xs.extend(dense)
            xs[-len(tt)] = y                       # exactly the state handed over
            us.extend(ua + (tt[:, None] / dur) * (ub - ua))
        y = y_end
        if samples:
            xs[-1] = y
        t_start += dur
    if not samples:
        return y
    if not ts:
        width = len(segments[0][1]) if len(segments) else 0
        return Flight(np.zeros(1), y[None, :].copy(), np.zeros((1, width)))
    return Flight(np.array(ts), np.array(xs), np.array(us))


_COMPILED: dict = {}


def compiled_flight(model):
    """SciPy's DOP853 method stepped in C (:func:`auvplan.numerics.dop853.dop853_function`) for
    chi' = F(chi, tau, theta) of one vehicle model, the thrust its parameter and the
    vehicle's numbers theta bound (one library per model structure); cached per model
    (a few at a time).
    """
    key = id(model)
    cached = _COMPILED.get(key)
    if cached is not None and cached[0] is model:
        return cached[1]
    import casadi as ca

    F = model.casadi_rhs()
    y = ca.SX.sym("y", F.size1_in(0))
    u = ca.SX.sym("u", F.size1_in(1))
    theta = ca.SX.sym("theta", F.size1_in(2))
    t = ca.SX.sym("t")
    integrate = dop853_function(
        ca.Function("flight", [y, ca.vertcat(u, theta), t], [ca.densify(F(y, u, theta))]),
        parameters=model.parameters)
    while len(_COMPILED) >= 4:
        del _COMPILED[next(iter(_COMPILED))]
    _COMPILED[key] = (model, integrate)
    return integrate


def fly(model, segments, chi0, rtol=1e-11, atol=1e-12, compiled: bool = False) -> np.ndarray:
    """The final state of a plan flown on a vehicle model (:func:`fly_segments`).

    Parameters
    ----------
    model : VehicleModel
        One vehicle, or a batch of K (:meth:`VehicleModel.batch`), flown in one
        integration of n_x K states.
    chi0 : ndarray, shape (n_x,)
        With a thruster lag: the 12 components and the initial thrusts; the segments
        are then the commands.
    compiled : bool
        Fly one vehicle's constant segments with :func:`compiled_flight` (the NLP's
        flight check: thousands of segments); False keeps the numpy evaluator of the
        model (``auvplan verify`` and STPP's re-flight: independent of the CasADi
        one the plans were computed with).

    Returns
    -------
    ndarray, shape (n_x,), or (K, n_x) for a batch
        NaN where the integration failed.
    """
    K = model.size
    nx = len(chi0)
    shape = (nx,) if K is None else (nx, K)
    y = np.asarray(chi0, float)
    y = (y if K is None else np.repeat(y[:, None], K, axis=1)).ravel()

    def rhs(yy, u):
        return model.rhs_array(yy.reshape(shape), u).ravel()

    integrate = compiled_flight(model) if compiled and K is None else None
    out = fly_segments(rhs, segments, y, rtol, atol, integrate=integrate)
    return out if K is None else out.reshape(shape).T


def fly_legs(model, segments, chi0, ends, rtol=1e-11, atol=1e-12,
             compiled: bool = False) -> np.ndarray:
    """The states where the legs of a plan end: ``segments`` flown with :func:`fly`
    from chi0, leg l ending after segment ``ends[l] - 1``.

    Parameters
    ----------
    ends : sequence of int, shape (legs,)
        Cumulative segment counts, the last ``len(segments)``.
    compiled : bool
        As in :func:`fly`.

    Returns
    -------
    ndarray, shape (legs, n_x)
        The state at each leg's end (the last row is the final state); NaN from where
        an integration failed.
    """
    out, x, a = [], np.asarray(chi0, float), 0
    for b in ends:
        x = fly(model, segments[a:b], x, rtol, atol, compiled) if b > a else x.copy()
        out.append(x)
        a = b
    return np.array(out)


def command_at(segments, t) -> np.ndarray:
    """The command of (duration, tau_start, tau_end) segments at times t, shape (K,) ->
    (K, n_u): linear inside each segment; at a junction, the segment that starts there.
    """
    t = np.atleast_1d(np.asarray(t, float))
    d = np.array([s[0] for s in segments], float)
    ends = np.cumsum(d)
    idx = np.minimum(np.searchsorted(ends, t, side="right"), len(segments) - 1)
    ua = np.array([s[1] for s in segments], float)[idx]
    ub = np.array([s[2] for s in segments], float)[idx]
    di = d[idx]
    w = np.where(di > 0, np.clip((t - (ends[idx] - di)) / np.where(di > 0, di, 1.0), 0.0,
                                 1.0), 0.0)
    return ua + w[:, None] * (ub - ua)


def states_at(rhs, segments, y0, times, samples: int, rtol=1e-11, atol=1e-12) -> np.ndarray:
    """The re-flight of :func:`fly_segments` (``samples`` dense points per segment)
    interpolated linearly at ``times`` (K,): (K, len(y0)). A junction's two samples
    count once (the first).
    """
    flight = fly_segments(rhs, segments, y0, rtol, atol, samples=samples)
    if flight is None:
        raise ValueError("the plan cannot be re-flown (the integration failed)")
    keep = np.concatenate([[True], np.diff(flight.time) > 0])
    return np.column_stack([np.interp(times, flight.time[keep], flight.state[keep, i])
                            for i in range(flight.state.shape[1])])


def state_violation(problem, states) -> tuple:
    """(largest violation of the problem's state limits over states (K, 12), the name
    of its component); (0.0, "") without limits.
    """
    if not len(problem.state_limited) or not len(states):
        return 0.0, ""
    v = problem.state_violation(states).max(axis=0)
    i = int(np.argmax(v))
    return (float(v[i]), STATE_NAMES[i]) if v[i] > 0 else (0.0, "")


def dense_violation(problem, segments, chi0, points: int = CHECK_POINTS,
                    rtol=1e-11, atol=1e-12, compiled: bool = False) -> tuple:
    """The state limits on a dense re-flight of ``segments`` (:func:`fly_segments`,
    at least ``points`` samples, two per segment at least); ``compiled`` as in
    :func:`fly`.

    Returns
    -------
    tuple
        (largest violation, its component's name, the final state); (inf, "?", NaN)
        if the re-flight fails.
    """
    samples = max(2, -(-points // max(len(segments), 1)))
    flight = fly_segments(problem.model.rhs_array, segments, chi0, rtol, atol,
                          samples=samples,
                          integrate=compiled_flight(problem.model) if compiled else None)
    if flight is None:
        return float("inf"), "?", np.full(len(chi0), np.nan)
    broken, name = state_violation(problem, flight.state)
    if problem.seabed is not None or problem.keep_out:
        from auvplan.model.obstacles import clearance

        into, what = clearance(problem, flight.state[:, :3])
        if into > broken:
            broken, name = into, what
    return broken, name, flight.state[-1]


def limit_phrase(name: str) -> str:
    """What a :func:`dense_violation` broke, for messages: ``the state limit on x`` or
    the seabed's altitude or a keep-out zone.
    """
    return f"the state limit on {name}" if name in STATE_NAMES else name


