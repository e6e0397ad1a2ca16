r"""Necessary conditions of reachability, checked before any solve (docs/methods.md,
"Missions that cannot be flown").

The kinetic energy :math:`K = \tfrac12 \nu^T M \nu` obeys, since the Kirchhoff form of
the Coriolis term does no work (:math:`\nu^T C(\nu)\nu = 0`),

.. math::

    \dot K = \nu^T \tau - \nu^T D(\nu)\nu - \nu^T g(\eta)
      \le \sum_i q_i(|\nu_i|), \qquad
    q_i(s) = (F_i + G_i)\, s - |d_{1,i}|\, s^2 - |d_{2,i}|\, s^3,

with F_i the larger thrust bound of degree of freedom i in absolute value and G_i a
bound of the restoring force or moment |g_i(eta)| over all attitudes. K can only grow
where the right-hand side is non-negative, a bounded set R of velocities, so no
trajectory ever has more kinetic energy than :math:`\max(K(\nu_0), \sup_R K)`. A final
velocity above that is unreachable, whatever the plan: the mission is reported as
``infeasible`` without a solve.

:math:`\sup_R K` is bounded from above by weak duality, with
:math:`K(\nu) \le \tfrac12 \sum_i a_i \nu_i^2`, :math:`a_i = \sum_j |M_{ij}|`
(Gershgorin): for every :math:`\mu > 0`,
:math:`\sup_R K \le \sum_i \sup_{s \ge 0} (\tfrac12 a_i s^2 + \mu\, q_i(s))`, minimised
over mu. The bound is rigorous but not tight: a final speed under it may still be
unreachable, and the solve then decides.
"""
from __future__ import annotations

import math

import numpy as np

from auvplan.model.vehicle import VehicleModel


def restoring_bounds(model) -> np.ndarray:
    """Upper bounds of |g_i(eta)| over all attitudes, shape (6,) (N, N m)."""
    wb = abs(float(model._WB))
    mx, my, mz = (abs(float(m)) for m in model._mom)
    return np.array([wb, wb, wb, my + mz, mz + mx, mx + my])


def energy_bound(problem) -> float:
    """An upper bound of the kinetic energy any trajectory can reach from rest, J
    (module docstring); ``inf`` when a degree of freedom has no damping.
    """
    model = problem.model
    v = model.vehicle
    lo, hi = problem.body_thrust_range
    F = np.maximum(np.abs(hi), np.abs(lo)) + restoring_bounds(model)
    c1 = np.abs(np.asarray(v.damping_linear, float))
    c2 = np.abs(np.asarray(v.damping_quadratic, float))
    a = np.abs(model.M).sum(axis=1)

    def dual(log_mu):
        mu = math.exp(log_mu)
        total = 0.0
        for i in range(6):
            b = 2 * mu * c1[i] - a[i]
            if c2[i] > 0:
                s = (-b + math.sqrt(b * b + 12 * mu * mu * c2[i] * F[i])) / (6 * mu * c2[i])
            elif b > 0:
                s = mu * F[i] / b
            else:
                return math.inf
            h = 0.5 * a[i] * s * s + mu * (F[i] * s - c1[i] * s * s - c2[i] * s ** 3)
            total += max(h, 0.0)
        return total

    grid = np.linspace(-12.0, 12.0, 97)
    values = np.array([dual(x) for x in grid])
    if not np.isfinite(values).any():
        return math.inf
    k = int(np.argmin(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    return float(min(values[k], _golden_minimum(dual, lo, hi, 1e-6)))


def _golden_minimum(f, lo: float, hi: float, xtol: float) -> float:
    """The smallest value of f found by a golden-section search on [lo, hi] to xtol
    (any mu gives a valid bound, so the search only tightens it; numpy's and the
    standard library's, so that the check before a solve does not import SciPy).
    """
    r = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - r * (b - a), a + r * (b - a)
    fc, fd = f(c), f(d)
    best = min(fc, fd)
    while b - a > xtol:
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - r * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + r * (b - a)
            fd = f(d)
        best = min(best, fc, fd)
    return best


def kinetic_energy(problem, chi) -> float:
    """1/2 nu_r^T M nu_r of a state, J: the kinetic energy of the motion through the
    water (nu_r = nu in still water; docs/model.md section 2a), the one the bound of
    the module docstring holds for.
    """
    nu = _water_velocity(problem, chi)
    return float(0.5 * nu @ problem.model.M @ nu)


def _water_velocity(problem, chi) -> np.ndarray:
    chi = np.asarray(chi, float)
    if isinstance(problem.model, VehicleModel):
        return problem.model.relative_velocity(chi)[0]
    return chi[6:12]


def steady_speed(problem) -> float:
    """The highest speed through the water of steady flight (constant velocity, no
    rotation) at full thrust, m/s.

    In steady flight the damping balances thrust and the restoring force: along body
    axis i, |X_u| s_i + |X_uu| s_i^2 <= F_i + g_i, with F_i the largest thrust and g
    the net buoyancy force, a vector of length |W - B| in the body frame. The largest
    |(s_X, s_Y, s_Z)| over the directions of g (the attitudes) bounds the speed; the
    directions are searched on a grid of the octant and the bound taken 1 % higher
    than the best found. Steady flight only: a transient may be faster for a while.
    """
    model = problem.model
    v = model.vehicle
    lo, hi = problem.body_thrust_range
    F = np.maximum(np.abs(hi), np.abs(lo))[:3]
    G = abs(float(model._WB))
    c1 = np.abs(np.asarray(v.damping_linear, float))[:3]
    c2 = np.abs(np.asarray(v.damping_quadratic, float))[:3]
    if np.any((c1 == 0) & (c2 == 0)):
        return math.inf
    a, b = np.meshgrid(np.linspace(0, np.pi / 2, 46), np.linspace(0, np.pi / 2, 46))
    g = G * np.stack([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)])
    force = F[:, None, None] + g
    quad = np.where(c2[:, None, None] > 0, c2[:, None, None], 1.0)
    s = np.where(c2[:, None, None] > 0,
                 (-c1[:, None, None] + np.sqrt(c1[:, None, None] ** 2
                                               + 4 * quad * force)) / (2 * quad),
                 force / np.where(c1 > 0, c1, 1.0)[:, None, None])
    return 1.01 * float(np.sqrt((s ** 2).sum(axis=0)).max())


def adverse_current(problem) -> str:
    """Why the current makes the mission hopeless, or ``""`` (docs/methods.md,
    "Missions that cannot be flown"): a current faster than the vehicle's steady speed
    through the water (:func:`steady_speed`) carries it downstream whatever it does, so
    a target upstream or across it, or holding station at the end, is out of reach.
    """
    if not isinstance(problem.model, VehicleModel):
        return ""
    if problem.model.field is not None:
        return _adverse_field(problem)
    vc = np.asarray(problem.model.current, float)
    speed = float(np.linalg.norm(vc))
    if speed == 0.0:
        return ""
    V = steady_speed(problem)
    if not speed > V:
        return ""
    along = float(np.dot(np.asarray(problem.chiT, float)[:3]
                         - np.asarray(problem.chi0, float)[:3], vc / speed))
    if along <= 0.0:
        where = "upstream" if along < 0 else "across the current"
        return (f"the current ({speed:.3g} m/s) is faster than the vehicle can swim "
                f"through the water (at most {V:.3g} m/s at full thrust in steady flight), "
                f"and the target lies {where} ({-along:.3g} m against it): the water "
                f"carries the vehicle away from it")
    needed = float(np.linalg.norm(_water_velocity(problem, problem.chiT)[:3]))
    start = float(np.linalg.norm(_water_velocity(problem, problem.chi0)[:3]))
    if needed > V and needed >= start and np.any(problem.chiT != problem.chi0):
        return (f"the final state needs {needed:.3g} m/s through the water (holding its "
                f"velocity over ground against the {speed:.3g} m/s current), more than "
                f"the {V:.3g} m/s the thrust sustains against the damping")
    return ""


def blind_axes(problem) -> str:
    """Why thrusters that give no force or moment along some body axes cannot fly the
    mission, or ``""``. Necessary conditions (docs/methods.md, "Missions that cannot be
    flown"): a position change needs some force; an attitude change needs some moment;
    a depth change needs heave force or a roll or pitch moment to tilt another force
    into the vertical.
    """
    lo, hi = problem.body_thrust_range
    none = np.abs(hi - lo) <= 1e-12 * max(float(np.max(hi - lo)), 1.0)
    names = ("X", "Y", "Z", "K", "M", "N")
    d = np.asarray(problem.chiT, float)[:6] - np.asarray(problem.chi0, float)[:6]
    if none[:3].all() and np.any(d[:3] != 0):
        return (f"the thrusters give no force along any body axis, but the mission moves "
                f"the vehicle by ({d[0]:g}, {d[1]:g}, {d[2]:g}) m")
    if none[3:].all() and np.any(d[3:] != 0):
        return ("the thrusters give no moment about any body axis, but the mission "
                "changes the attitude")
    if none[2] and none[3] and none[4] and d[2] != 0:
        return (f"the thrusters give no {names[2]} force and no {names[3]} or "
                f"{names[4]} moment to tilt another force into the vertical, but the "
                f"mission changes the depth by {d[2]:g} m")
    return ""


#: Points of a leg's straight line where a gridded current is looked at.
LINE_POINTS = 21


def _adverse_field(problem) -> str:
    """:func:`adverse_current` in a gridded current: hopeless where, all along the
    straight line from the start to the target, the water is faster than the vehicle
    can swim and carries it away from the target (its component along the line is not
    positive), looked at on :data:`LINE_POINTS` points at t = 0.
    """
    P, vc, d, length = _on_line(problem, problem.chi0, problem.chiT)
    if length == 0.0:
        return ""
    speed = np.linalg.norm(vc, axis=1)
    V = steady_speed(problem)
    along = vc @ (d / length)
    if not np.all((speed > V) & (along <= 0.0)):
        return ""
    k = int(np.argmin(speed))
    return (f"the current is faster than the vehicle can swim through the water (at most "
            f"{V:.3g} m/s at full thrust in steady flight) all along the straight line, "
            f"{speed[k]:.3g} m/s at its slowest (at x = {P[k, 0]:.3g}, y = {P[k, 1]:.3g} "
            f"m), and carries the vehicle away from the target {length:.3g} m off")


def _on_line(problem, start, end) -> tuple:
    """The straight line from ``start`` to ``end`` (states or positions):
    :data:`LINE_POINTS` positions P (K, 3), the current there (K, 3, at t = 0), the
    direction d = end - start and its length.
    """
    a, b = np.asarray(start, float)[:3], np.asarray(end, float)[:3]
    s = np.linspace(0.0, 1.0, LINE_POINTS)
    P = a[None] + s[:, None] * (b - a)[None]
    return P, problem.model.current_at(P), b - a, float(np.linalg.norm(b - a))


def level_speed(problem) -> float:
    """The vehicle's top steady speed through the water in level flight, m/s: the
    largest over body directions b in the horizontal plane (crabbing) of the speed s at
    which the surge and sway thrusts balance the damping, |d1_i| s |b_i| + |d2_i| s^2
    b_i^2 <= F_i. An estimate, not a bound (:func:`steady_speed` bounds it over all
    attitudes): what the diagnosis of a failed solve compares a current with.
    """
    from auvplan.model.stability import steady_speed as balance

    v = problem.model.vehicle
    lo, hi = problem.body_thrust_range
    angles = np.linspace(0.0, 2 * np.pi, 721)
    b = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    F = np.where(b > 0, hi[:2], -lo[:2])
    c1 = np.abs(np.asarray(v.damping_linear, float))[:2] * np.abs(b)
    c2 = np.abs(np.asarray(v.damping_quadratic, float))[:2] * b * b
    s = np.where(np.abs(b) < 1e-12, np.inf, balance(F, c1, c2))
    return float(s.min(axis=1).max())


def hopeless_legs(problem) -> str:
    """After a solve that failed: the first leg whose target lies against a current
    faster than the vehicle's level top speed (:func:`level_speed`), in words, or "".
    Looked at on each leg's straight line (in a gridded current, where it is slowest).
    """
    if not isinstance(problem.model, VehicleModel):
        return ""
    V = level_speed(problem)
    ends = problem.junctions()
    names = ["the start"] + [f"waypoint {k + 1}" for k in range(problem.legs - 1)] + [
        "the final state"]
    for l in range(problem.legs):
        P, vc, d, length = _on_line(problem, ends[l], ends[l + 1])
        if length == 0.0:
            continue
        speed = np.linalg.norm(vc, axis=1)
        against = -(vc @ (d / length))
        if np.all(speed > V) and np.all(against >= 0.0):
            k = int(np.argmin(speed))
            leg = f"leg {l + 1} (from {names[l]} to {names[l + 1]}, {length:.3g} m)"
            return (f"{leg} runs against a current of {speed[k]:.3g} m/s (at x = "
                    f"{P[k, 0]:.3g}, y = {P[k, 1]:.3g} m, its slowest on the leg), faster "
                    f"than the vehicle's level top speed through the water, "
                    f"{V:.3g} m/s at full surge and sway thrust (tilted to bring its "
                    f"heave thrust to bear it could reach {steady_speed(problem):.3g} m/s "
                    f"at most): the water carries it away from {names[l + 1]}")
    return ""


def legs_unreachable(problem) -> str:
    """:func:`unreachable` for each leg of a mission with waypoints: the first leg that
    cannot be flown, named (its ends are the waypoints, where they give a position, and
    the legs' straight-line guesses elsewhere, :meth:`Problem.junctions`).
    """
    if problem.legs == 1:
        return unreachable(problem)
    ends = problem.junctions()
    names = ["the start"] + [f"waypoint {k + 1}" for k in range(problem.legs - 1)] + [
        "the final state"]
    for l in range(problem.legs):
        leg = problem.leg(ends[l], ends[l + 1])
        reason = blind_axes(leg) or adverse_current(leg)
        if reason:
            return f"leg {l + 1} (from {names[l]} to {names[l + 1]}): {reason}"
    return ""


def unreachable(problem) -> str:
    """Why the mission cannot be flown, or ``""`` when the necessary conditions hold.

    Checked: the thrusters' blind axes (:func:`blind_axes`), a current faster than the
    vehicle (:func:`adverse_current`), and the final kinetic energy through the water
    against :func:`energy_bound` (and the initial kinetic energy, which may be higher).
    """
    if not isinstance(problem.model, VehicleModel) or len(problem.chiT) != 12:
        return ""
    reason = blind_axes(problem) or adverse_current(problem)
    if reason:
        return reason
    K_T = kinetic_energy(problem, problem.chiT)
    if K_T == 0.0:
        return ""
    K_0 = kinetic_energy(problem, problem.chi0)
    bound = energy_bound(problem)
    if K_T > max(K_0, bound) * (1 + 1e-9):
        return (f"the final velocity cannot be reached: its kinetic energy "
                f"{K_T:.4g} J exceeds {bound:.4g} J, the most the thrust can sustain "
                f"against the damping (and the initial {K_0:.4g} J)")
    return ""
