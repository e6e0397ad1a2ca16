"""The NLP method: candidate cold starts on a stable first grid, then refinement with
primal-dual warm starts until the answer stops depending on the grid.

Grids (docs/methods.md, "Grids"). By default (``NlpSettings.refine`` unset) the grid is
chosen from the vehicle: the first N keeps h |lambda_max| within half of Heun's
stability bound (:mod:`auvplan.model.stability`) for the estimated transfer time
(:func:`~auvplan.methods.nlp.starts.time_scale`), and every solved T is checked again against
the margin (a level whose solved T breaks it is followed by a finer one). Levels
double N (or more, when the flown control is far off) until three things hold on the
last one: the step is stable for the solved T, the
Richardson estimate of the error in T, |T_N - T_N/2| / 3 (Heun is second order), is
at most ``accuracy`` times T, and the control flown with DOP853 ends within
``flight_tolerance`` of the target. An explicit ``refine`` (or ``--nodes``) is solved as
given, with a warning (on the progress channel and in the result) for every level that
breaks the stability bound.

Smoothing: every warm-started level minimises T plus a small thrust-effort term,
rho E with rho = ``smoothing`` * T_prev and E the mean squared thrust in its ranges
(docs/model.md section 5). On singular arcs the Heun NLP has many near-equivalent
controls, and without the term Ipopt returns thrust that chatters between its bounds at
the grid's own frequency, whose flight error falls only as h^2 everywhere (40 m
transit: 2.2e-2 at N = 2200, 202 iterations); with it the same level ends smooth in 25
iterations, flies to 4.8e-4, and T moves by 4e-6 relative. The term's Hessian is
diagonal, so the KKT matrix keeps the steps' pattern. The cold level is solved without
it (on the cold grid a smoothing term steered the same mission into a local optimum
0.8 % slower).

Cold starts (:mod:`auvplan.methods.nlp.starts`; :func:`_first_level`): the first level is
solved from every candidate start on one compiled model, each capped at
``start_max_iter`` Ipopt iterations, to Ipopt's tolerance :data:`COLD_TOL`, with T
at least :data:`COLD_TIME_FLOOR` times its estimate and Ipopt's barrier kept above
their infeasibility (:data:`COLD_OPTIONS`); the converged candidate with the
smallest T wins (the first in order on a tie). Every further level is warm-started,
primal and dual, from the previous one
(:func:`~auvplan.methods.nlp.transcription.interpolate`) and solved to ``tol``; a grid of one
level is polished to ``tol`` on itself the same way.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import NamedTuple

import numpy as np

from auvplan.config.loader import Mission, NlpSettings, Objective, STATE_NAMES
from auvplan.numerics.flight import STATE_TOLERANCE, dense_violation, fly_legs, plan_segments
from auvplan.model.stability import DEFAULT_MARGIN, stiffness
from auvplan.solvers.ipopt import SolveReport
from auvplan.numerics.parallel import map_forked, workers
from auvplan.model.problem import Problem
from auvplan.model.reach import unreachable
from auvplan.methods.result import CONVERGED, NOT_SOLVED, Leg, LevelStats, NlpResult, StartOutcome
from auvplan.model.structure import switching_structure
from auvplan.methods.nlp import transcription as tr
from auvplan.methods.nlp.backends import get_backend
from auvplan.methods.nlp.starts import (Start, default_starts, leg_times, plan_start, straight_line,
                     time_scale)

__all__ = ["solve_nlp", "solve_problem", "ipopt_options", "time_scale", "straight_line",
           "flight_error", "time_slack"]

#: Refinement factor of the automatic grids, and the largest one: a level whose flown
#: control misses the target by e refines by sqrt(e / flight_tolerance) (Heun's error
#: goes as h^2), within [REFINE_FACTOR, MAX_FACTOR].
REFINE_FACTOR = 2
MAX_FACTOR = 4
#: Fraction of the stability bound used by the first automatic grid. It is built for
#: the *estimated* T, which can fall short of the optimum by tens of percent, and cold
#: starts near the edge of the bound converge badly (paper vehicle, 10 m sideways:
#: no start converged in 300 iterations at h |lambda| = 1.7, all did at 1.2).
COLD_MARGIN = 0.5
#: Ipopt options of the cold starts (user options override them). A degenerate start
#: can drive Ipopt's Hessian regularisation up to 1e15 with many factorisations per
#: iteration (the straight line of a 40 m transit: minutes for 100 iterations); capped
#: at 1e8, such a start simply fails its 300 iterations in seconds. Ipopt's adaptive
#: barrier lets mu fall to 1e-7 .. 1e-11 while a cold start is still far from
#: stationary (dual infeasibility near 1e-3), and the steps along the bounds shrink to
#: a tenth; Ipopt's safeguard keeps mu at least 0.1 times the primal and dual
#: infeasibility relative to the start's own (docs/methods.md, "Cold starts"; the
#: 180-degree turn's tilted starts 198 and 171 -> 87 and 145 iterations).
COLD_OPTIONS = {"max_hessian_perturbation": 1e8, "adaptive_mu_safeguard_factor": 0.1}
#: Ipopt's ``tol`` of the cold starts (the winner is then polished to ``tol``): where
#: a start stands after the tolerance 1e-4 decides the basin, and the iterations from
#: there to 1e-8 without the smoothing term wander along the singular arcs (40 m
#: transit, the winning start: 104 against 228 iterations; docs/performance.md).
COLD_TOL = 1e-4
#: Lower bound on T of the cold starts, times the estimated T: without it the first
#: iterations of a cold start shrink T to a fraction of any feasible value and the
#: restoration phase then lands far above the optimum (40 m transit: T from 55 to 3 s,
#: then 113 s; docs/performance.md). A winner on the floor is solved again without it.
COLD_TIME_FLOOR = 0.5


def ipopt_options(settings: NlpSettings) -> dict:
    """The Ipopt options of the settings (backend defaults are merged under them)."""
    opts = {"tol": settings.tol, "max_iter": settings.max_iter}
    if settings.time_limit is not None:
        opts["max_wall_time"] = float(settings.time_limit)
    opts.update(settings.ipopt)
    return opts


def solve_nlp(mission: Mission, settings: NlpSettings | None = None, progress=None,
              plan=None, default_starts_too: bool = True,
              first_level_only: bool = False) -> NlpResult:
    """Solve the discretised time-optimal problem of a mission.

    Parameters
    ----------
    mission : Mission
    settings : NlpSettings, optional
        Defaults to ``mission.nlp``.
    progress : callable, optional
        Called as ``progress(message)`` at each stage.
    plan : NlpResult or StppResult, optional
        A plan of the same mission to start from (the ``plan`` candidate).
    default_starts_too : bool
        With a plan: also try the default candidates (else the plan alone).
    first_level_only : bool
        Stop after the first level whose step is stable for its solved T (the STPP
        warm start needs the switching structure, not the last digit of T).

    Returns
    -------
    NlpResult
        With the status of the last level reached. Refinement stops at the first level
        that does not converge; its (unconverged) point is what the result holds.
    """
    settings = settings or mission.nlp
    result = solve_problem(Problem.from_mission(mission), settings, progress, plan=plan,
                           default_starts_too=default_starts_too,
                           first_level_only=first_level_only)
    if not result.converged and math.isfinite(mission.objective.final_time[1]):
        _explain_final_time(mission, settings, result, progress)
    result.mission = mission
    result.inputs = mission.inputs
    return result


def _explain_final_time(mission, settings, result, progress):
    """An NLP with a final-time bound that did not converge: when the mission's
    minimum time (solved on the first stable grid) is above the bound, that is the
    reason, and the mission is infeasible as posed (docs/methods.md, "Missions that
    cannot be flown")."""
    say = progress or (lambda msg: None)
    lo, hi = mission.objective.final_time
    say(f"the NLP with T <= {hi:g} s did not converge: solving for the minimum time")
    fastest = solve_problem(Problem.from_mission(dataclasses.replace(
        mission, objective=Objective())), settings, progress, first_level_only=True)
    if not fastest.converged:
        return
    T_min = fastest.final_time / (1 + time_slack(fastest))  # below the continuous T_min
    if T_min > hi:
        bound = f"final_time {hi:g} s" if lo == hi else f"final_time at most {hi:g} s"
        result.status = "infeasible"
        result.diagnosis = (f"{bound}: the minimum time of this mission is "
                            f"{fastest.final_time:.2f} s")


#: Relative discretisation error assumed for an NLP without an estimate of its own
#: (explicit grids of a single level).
DEFAULT_TIME_SLACK = 1e-3


def time_slack(result: NlpResult) -> float:
    """How far above the continuous optimum the NLP's T may lie, relative: twice the
    Richardson estimate of its last level (:data:`DEFAULT_TIME_SLACK` without one),
    and at least 1e-4, plus the cost of the smoothing term over T (what the term may
    have traded T for: measured below it, docs/model.md section 5)."""
    if not result.levels:
        return DEFAULT_TIME_SLACK
    last = result.levels[-1]
    est = last.time_error
    slack = max(2 * est, 1e-4) if est == est else DEFAULT_TIME_SLACK
    return slack + last.smoothing_cost / result.final_time


def leg_misses(problem, time, control, nodes=None) -> np.ndarray:
    """How far the piecewise-constant control on the grid ``time`` (N + 1,), flown
    with DOP853 from chi_0, misses the end of every leg (``nodes`` intervals each,
    default one leg): the waypoints (:meth:`~auvplan.model.problem.Problem.waypoint_miss`)
    and max |chi(T) - chi_T| (what ``auvplan verify`` measures), shape (legs,), in
    the state's units."""
    segments = [(d, u, u) for d, u in zip(np.diff(time), control)]
    ends = np.cumsum(nodes) if nodes is not None else [len(segments)]
    states = fly_legs(problem.model, segments, problem.chi0, ends, rtol=1e-9, atol=1e-10,
                      compiled=hasattr(problem.model, "casadi_rhs"))
    terminal = float(np.max(np.abs(states[-1][:len(problem.chiT)] - problem.chiT)))
    inner = (problem.waypoint_miss(states[:-1]) if len(ends) > 1 else np.zeros(0))
    return np.append(inner, terminal)


def flight_error(problem, time, control, nodes=None) -> float:
    """The largest of :func:`leg_misses`: the flown control's worst miss of a waypoint
    or of the final state."""
    return float(np.max(leg_misses(problem, time, control, nodes)))


def _split_nodes(N: int, durations) -> tuple:
    """N intervals shared among legs in proportion to their durations (at least one
    each; the total is N)."""
    durations = np.asarray(durations, float)
    if len(durations) == 1:
        return (int(N),)
    share = np.maximum(1, np.floor(N * durations / durations.sum()).astype(int))
    while share.sum() < N:  # the remainder to the legs with the coarsest steps
        share[int(np.argmax(durations / share))] += 1
    while share.sum() > N and share.max() > 1:
        share[int(np.argmax(share))] -= 1
    return tuple(int(n) for n in share)


def _round_nodes(n: int) -> int:
    """Grid sizes in steps of 10 (20 at least)."""
    return max(20, int(math.ceil(n / 10.0)) * 10)


def _stability_warning(stiff, durations, nodes, margin, what):
    """The warning of a grid whose coarsest leg breaks the stability bound ("" if
    none does)."""
    ratios = [stiff.step_ratio(T, n) for T, n in zip(durations, nodes)]
    l = int(np.argmax(ratios))
    ratio, T, N = ratios[l], float(durations[l]), int(nodes[l])
    if ratio <= margin + 1e-12:
        return ""
    leg = f" (leg {l + 1})" if len(nodes) > 1 else ""
    return (f"N = {N}{leg} breaks Heun's stability bound for the {what} T = {T:.4g} s: "
            f"h |lambda| = {2 * ratio:.3g} > {2 * margin:.3g} (fastest mode "
            f"{stiff.rate:.3g} 1/s); the NLP may exploit numerical growth; use N >= "
            f"{stiff.min_nodes(T, margin)} or the automatic grid")


def solve_problem(problem, settings: NlpSettings, progress=None, plan=None,
                  default_starts_too: bool = True,
                  first_level_only: bool = False) -> NlpResult:
    """:func:`solve_nlp` for a :class:`~auvplan.model.problem.Problem` (or any object with
    ``rhs``, ``chi0``, ``chiT``, ``tau_min``, ``tau_max`` and ``model.rhs_array``; the
    stability bound and the tilted starts need a vehicle model)."""
    backend = get_backend(settings.solver)
    options = ipopt_options(settings)
    say = progress or (lambda msg: None)
    t_start = time.perf_counter()
    vehicle = getattr(problem.model, "vehicle", None) is not None and len(problem.chiT) == 12
    stiff = stiffness(problem) if vehicle else None
    margin = settings.margin if settings.margin is not None else DEFAULT_MARGIN
    warnings = []

    def warn(message):
        if message:
            warnings.append(message)
            say(f"warning: {message}")

    reason = unreachable(problem) if vehicle else ""
    if reason:
        say(f"infeasible before any solve: {reason}")
        return _unsolved(problem, "infeasible", reason, backend.name, options, t_start,
                         stiff, warnings)
    legs = getattr(problem, "legs", 1)
    T_legs = leg_times(problem)            # the legs' estimated durations, s
    T_est = (plan.final_time if plan is not None and not default_starts_too
             else float(T_legs.sum()))
    T_lo, T_hi = getattr(problem, "final_time_bounds", (-math.inf, math.inf))
    T_est = min(max(T_est, T_lo), T_hi) if not getattr(problem, "energy_weight", 0.0) \
        else (T_hi if math.isfinite(T_hi) else max(T_est, T_lo))
    T_legs = T_legs * (T_est / T_legs.sum())
    if plan is not None and len(getattr(plan, "legs", ())) == legs:
        T_plan = plan.leg_durations
        if not default_starts_too:
            T_legs = T_plan
    else:
        T_plan = T_legs * (plan.final_time / T_est) if plan is not None else None
    auto = settings.refine is None
    if auto:
        cold_margin = min(margin, COLD_MARGIN)
        N = tuple(_round_nodes(stiff.min_nodes(T_l, cold_margin)) if stiff else 100
                  for T_l in T_legs)
        if T_plan is not None and stiff is not None:
            N = tuple(max(n, _round_nodes(stiff.min_nodes(T_l, cold_margin)))
                      for n, T_l in zip(N, T_plan))
        schedule = [N]
    else:
        schedule = [_split_nodes(settings.refine[0], T_legs)]
        if stiff is not None:
            warn(_stability_warning(stiff, T_legs, schedule[0], margin, "estimated"))
    levels = []
    level_iterates = []
    level_costates = {}
    previous = None
    while True:
        nodes = schedule[len(levels)]
        N = sum(nodes)
        t_level = time.perf_counter()
        if previous is None:
            stats, previous, compiled = _first_level(
                problem, backend, nodes, options, settings, T_legs, plan,
                default_starts_too, progress,
                polish=not auto and len(settings.refine) == 1)
        else:
            rho = settings.smoothing * previous.final_time   # docs/model.md section 5
            compiled = backend.compile(problem, nodes, options, smoothing=rho)
            compiled.monitor = getattr(progress, "iteration", None)
            chi_n, tau_n, lam_n, z_n = tr.interpolate(previous, nodes)
            compiled.initialise(previous.durations, chi_n, tau_n, lam_n, z_n)
            say(f"N = {N}: warm start from T = {previous.final_time:.6f}")
            report = compiled.solve(warm_start=True)
            previous = compiled.extract()
            stats = LevelStats(nodes=N, status=report.status,
                               ipopt_status=report.ipopt_status,
                               iterations=report.iterations, final_time=previous.final_time,
                               constraint_violation=report.constraint_violation,
                               times=dict(report.times), iterations_total=report.iterations,
                               warm_start=True, smoothing=rho,
                               smoothing_cost=rho * tr.Effort.of(problem).value(
                                   previous.control))
        stats.leg_nodes = tuple(nodes)
        for key, value in compiled.setup_times.items():
            stats.times[key] = stats.times.get(key, 0.0) + value
        levels.append(stats)
        level_iterates.append(previous)
        level_costates[N] = (previous.final_time, previous.costate)
        if stats.status not in CONVERGED:
            stats.times["total"] = time.perf_counter() - t_level
            say(f"N = {N}: {stats.status} after {stats.iterations} iterations")
            break
        T, T_l = previous.final_time, previous.durations
        if stiff is not None:
            stats.step_ratio = _step_ratio(stiff, T_l, nodes)
        if len(levels) > 1:
            T_prev, N_prev = levels[-2].final_time, levels[-2].nodes
            r2 = (N / N_prev) ** 2
            stats.time_error = abs(T - T_prev) / (r2 - 1) / T
            if not getattr(problem, "is_time_optimal", True):  # Richardson on J instead
                J, J_prev = (_plain_objective(problem, it) for it in
                             (previous, level_iterates[-2]))
                stats.time_error = abs(J - J_prev) / (r2 - 1) / max(abs(J), 1e-12)
        if auto and not first_level_only:
            stats.flight_error = flight_error(problem, previous.time, previous.control,
                                              nodes)
        stats.times["total"] = time.perf_counter() - t_level
        say(f"N = {N}: {stats.status}, T = {T:.6f} s, {stats.iterations} iterations, "
            f"{stats.times['total']:.1f} s" + _level_note(stats))
        if not auto:
            if stiff is not None:
                warn(_stability_warning(stiff, T_l, nodes, margin, "solved"))
            if len(levels) == len(settings.refine):
                break
            schedule.append(_split_nodes(settings.refine[len(levels)], T_l))
            continue
        stable = stiff is None or stats.step_ratio <= margin + 1e-12
        if first_level_only and stable:
            break
        done = (stable and stats.time_error <= settings.accuracy
                and stats.flight_error <= settings.flight_tolerance)
        if done:
            break
        factor = REFINE_FACTOR
        if stats.flight_error > settings.flight_tolerance:  # Heun: the error goes as h^2
            need = math.sqrt(stats.flight_error / settings.flight_tolerance) * 1.1
            factor = max(factor, min(need, MAX_FACTOR))
        nodes_next = tuple(
            max(_round_nodes(factor * n) if factor > REFINE_FACTOR else REFINE_FACTOR * n,
                _round_nodes(stiff.min_nodes(t, margin)) if stiff is not None else 0)
            for n, t in zip(nodes, T_l))
        if sum(nodes_next) > settings.max_nodes:
            warn(f"the automatic grid stopped at N = {N} (max_nodes {settings.max_nodes}): "
                 f"estimated error in T {stats.time_error:.2g} (accuracy "
                 f"{settings.accuracy:g}), flight error {stats.flight_error:.2g}")
            if stiff is not None:
                warn(_stability_warning(stiff, T_l, nodes, margin, "solved"))
            break
        schedule.append(nodes_next)
    final = previous
    last = levels[-1]
    result = NlpResult(
        status=last.status, final_time=final.final_time, time=final.time,
        state=final.state, control=final.control, costate=final.costate, levels=levels,
        solver=backend.name, wall_time=time.perf_counter() - t_start, options=options)
    result.legs = _legs(problem, final)
    result.level_costates = level_costates
    result.warnings = warnings
    result.start = levels[0].winner
    result.stiffness = stiff.rate if stiff is not None else float("nan")
    if hasattr(problem, "energy") and final.control.size:
        result.energy = problem.energy(np.diff(final.time), final.control)
    result.structure = switching_structure(result.time, final.control, problem.tau_min,
                                           problem.tau_max,
                                           control_names=getattr(problem, "control_names",
                                                                 None))
    if result.converged and len(getattr(problem, "state_limited", ())):
        _check_limits(problem, result, warn)
    if not result.converged:
        result.diagnosis = diagnose(problem, result)
    return result


def _plain_objective(problem, it: tr.Iterate) -> float:
    """J = a T + b E of a level's solution (without the smoothing term)."""
    return (problem.time_weight * it.final_time
            + problem.energy_weight * problem.energy(np.diff(it.time), it.control))


def _step_ratio(stiff, durations, nodes) -> float:
    """h |lambda_max| / 2 of the coarsest leg (at most the margin on a stable grid)."""
    return max(stiff.step_ratio(T, n) for T, n in zip(durations, nodes))


def _legs(problem, it: tr.Iterate) -> list:
    """The :class:`~auvplan.methods.result.Leg` records of a solution: start, duration, grid
    and how far its re-flown control misses each leg's end (:func:`leg_misses`)."""
    if not np.all(np.isfinite(it.state)) or not np.isfinite(it.final_time):
        misses = np.full(len(it.nodes), np.nan)
    else:
        misses = leg_misses(problem, it.time, it.control, it.nodes)
    starts = np.concatenate([[0.0], np.cumsum(it.durations)[:-1]])
    return [Leg(start=float(a), duration=float(d), miss=float(e), nodes=int(n))
            for a, d, e, n in zip(starts, it.durations, misses, it.nodes)]


def _check_limits(problem, result, warn):
    """The state limits on the dense DOP853 re-flight of the NLP control: recorded, and
    above :data:`auvplan.numerics.flight.STATE_TOLERANCE` the result is not converged (the nodes
    obey the limits; between them the flight strays by up to its flight error)."""

    broken, name, _ = dense_violation(problem, plan_segments(result), problem.chi0)
    result.state_violation = broken
    if broken > STATE_TOLERANCE["nlp"]:
        warn(f"the flown control breaks the state limit on {name} by {broken:.2g} "
             f"(tolerance {STATE_TOLERANCE['nlp']:g}): not converged")
        result.status = "not_converged"


def _level_note(stats) -> str:
    parts = []
    if stats.step_ratio == stats.step_ratio:
        parts.append(f"h|lambda| = {2 * stats.step_ratio:.2f}")
    if stats.time_error == stats.time_error:
        parts.append(f"error in T ~ {stats.time_error:.1e}")
    if stats.flight_error == stats.flight_error:
        parts.append(f"flight error {stats.flight_error:.1e}")
    return f" ({', '.join(parts)})" if parts else ""


def _unsolved(problem, status, reason, solver, options, t_start, stiff, warnings):
    """An NLP result without a solve (a mission found unreachable beforehand)."""
    N = getattr(problem, "legs", 1)
    line = straight_line(problem, (1,) * N)
    result = NlpResult(
        status=status, final_time=float("nan"), time=np.linspace(0.0, 1.0, N + 1),
        state=line,
        control=np.zeros((N, len(problem.tau_min))),
        costate=np.full((N, len(problem.chi0)), np.nan),
        levels=[LevelStats(nodes=0, status=status, ipopt_status=NOT_SOLVED,
                           iterations=0, final_time=float("nan"),
                           constraint_violation=float("nan"))],
        solver=solver, wall_time=time.perf_counter() - t_start, options=options)
    result.diagnosis = reason
    result.warnings = warnings
    result.stiffness = stiff.rate if stiff is not None else float("nan")
    return result


def _candidates(problem, N, settings, T_legs, plan, default_starts_too):
    """The cold starts on the grid N (per leg); T_legs the legs' estimated durations
    (``initial_times`` scale them to each T0 given)."""
    out = []
    if plan is not None:
        out.append(plan_start(problem, plan, N))
    if getattr(problem, "legs", 1) > 1 and (plan is None or default_starts_too):
        start = stop_and_go(problem, N, settings)
        if start is not None:
            out.append(start)
    if plan is None or default_starts_too:
        T_est = float(np.sum(T_legs))
        times = settings.initial_times or (T_est,)
        for T0 in times:
            starts = default_starts(problem, N, np.asarray(T_legs) * (T0 / T_est))
            if settings.starts:  # those named in nlp.starts; the line where none applies
                starts = [s for s in starts if s.name in settings.starts] or starts[:1]
            if len(times) > 1:  # name the start by its T0 too
                starts = [dataclasses.replace(s, name=f"{s.name}@{T0:g}") for s in starts]
            out.extend(starts)
    return out


def _time_floor(problem, T_est: float):
    """The problem with T >= :data:`COLD_TIME_FLOOR` T_est for the cold starts (the
    problem itself where a floor does not apply: waypoints, a cost other than T, a
    bound of its own at least as high)."""
    if (not dataclasses.is_dataclass(problem) or getattr(problem, "legs", 1) > 1
            or not getattr(problem, "is_time_optimal", False)):
        return problem
    lo, hi = problem.final_time_bounds
    floor = COLD_TIME_FLOOR * T_est
    if not math.isfinite(T_est) or floor <= lo or floor >= hi:
        return problem
    return dataclasses.replace(problem, final_time_bounds=(floor, hi))


def _first_level(problem, backend, nodes, options, settings, T_legs, plan,
                 default_starts_too, progress, polish: bool = False):
    """The first grid: every candidate start to Ipopt's tolerance :data:`COLD_TOL`
    with T floored (:func:`_time_floor`); with ``polish`` (a grid of one level) the
    winner is then solved to ``tol`` on the same grid, warm-started primal-dual,
    without the floor (docs/methods.md, "Cold starts"). A winner that ends on the
    floor means the floor was wrong for this mission: the starts are solved again
    without it.

    Returns
    -------
    stats : LevelStats
        The starts' outcomes (at the loose tolerance) and the winner's name; the
        status and iterations of the winner, or of the polish; ``iterations_total``
        of all solves.
    best : transcription.Iterate
    compiled : Compiled
        The NLP holding ``best``.
    """
    say = progress or (lambda msg: None)
    N = sum(nodes)
    cold = dict(COLD_OPTIONS, **options)
    cold["max_iter"] = min(settings.max_iter, settings.start_max_iter)
    cold["tol"] = max(float(options.get("tol", COLD_TOL)), COLD_TOL)
    T_est = float(np.sum(T_legs))
    floored = _time_floor(problem, T_est)
    starts = _candidates(problem, nodes, settings, T_legs, plan, default_starts_too)
    # with waypoints the feasible starts first (a given plan, stop-and-go), the line
    # and tilted ones only if none of them converges (docs/methods.md, "Waypoints")
    feasible = ("plan", "stop-and-go")
    first = ([s for s in starts if s.name in feasible]
             if any(s.name == "stop-and-go" for s in starts) else starts)
    rest = [s for s in starts if all(s is not f for f in first)]
    spent = 0   # iterations of starts solved again without the floor
    while True:
        compiled = backend.compile(floored, nodes, cold)
        compiled.monitor = getattr(progress, "iteration", None)
        stats, best = _cold_level(compiled, N, first, say, settings.jobs)
        if stats.status not in CONVERGED and rest:
            outcomes, spent_first = stats.starts, stats.iterations_total
            stats, best = _cold_level(compiled, N, rest, say, settings.jobs)
            stats.starts = outcomes + stats.starts
            stats.iterations_total += spent_first
        if (floored is problem or stats.status not in CONVERGED
                or best.final_time > floored.final_time_bounds[0] * (1 + 1e-6)):
            break
        floor = floored.final_time_bounds[0]
        say(f"N = {N}: the winner ends on the cold floor T >= {floor:.4g} s: the starts "
            f"again without it")
        spent += stats.iterations_total
        floored = problem
    stats.iterations_total += spent
    if stats.status not in CONVERGED or not polish:
        return stats, best, compiled
    times = dict(stats.times)
    for key, value in compiled.setup_times.items():  # the polish's are added by the caller
        times[key] = times.get(key, 0.0) + value
    compiled = backend.compile(problem, nodes, options)
    compiled.monitor = getattr(progress, "iteration", None)
    compiled.initialise(best.durations, best.state, best.control, costate=best.costate,
                        bound_dual=best.bound_dual)
    say(f"N = {N}: '{stats.winner}' polished from T = {best.final_time:.6f}")
    report = compiled.solve(warm_start=True)
    polished = compiled.extract()
    for key, value in report.times.items():
        times[key] = times.get(key, 0.0) + value
    stats = dataclasses.replace(
        stats, status=report.status, ipopt_status=report.ipopt_status,
        iterations=report.iterations, final_time=polished.final_time,
        constraint_violation=report.constraint_violation, times=times,
        iterations_total=stats.iterations_total + report.iterations)
    return stats, polished, compiled


def stop_and_go(problem, N, settings: NlpSettings):
    """The ``stop-and-go`` start of a problem with waypoints (docs/methods.md,
    "Waypoints"): every leg solved on its own, from rest at one junction guess
    (:meth:`~auvplan.model.problem.Problem.junctions`: the waypoint's components, the free
    ones interpolated) to rest at the next, on its first stable grid, and the legs'
    solutions laid end to end on the grid N. It meets every waypoint, so Ipopt starts
    the whole mission from a feasible plan and trades the stops away. None if a leg
    does not converge.

    The dynamics do not depend on the position (docs/model.md: g(eta) depends on the
    attitude, the current is uniform), so without limits on x, y and z a leg is solved
    once per displacement and end states, and repeated legs (a lawnmower's lanes)
    reuse it, shifted.
    """
    ends = problem.junctions()
    nodes = tr.leg_nodes(problem, N)
    shift = not np.any(np.isfinite(problem.chi_min[:3]) | np.isfinite(problem.chi_max[:3]))
    solved = {}
    chi, tau, durations = [ends[:1]], [], []
    for l, n in enumerate(nodes):
        a, b = ends[l].copy(), ends[l + 1].copy()
        origin = a[:3].copy() if shift else np.zeros(3)
        a[:3] -= origin
        b[:3] -= origin
        key = (a.tobytes(), b.tobytes())
        if key not in solved:
            leg = problem.leg(a, b)
            solved[key] = (leg, solve_problem(leg, settings, first_level_only=True))
        leg, res = solved[key]
        if not res.converged:
            return None
        start = plan_start(leg, res, n)
        state = start.state[1:].copy()
        state[:, :3] += origin
        chi.append(state)
        tau.append(start.control)
        durations.append(res.final_time)
    return Start("stop-and-go", float(np.sum(durations)), np.vstack(chi), np.vstack(tau),
                 np.array(durations))


def diagnose(problem, result: NlpResult) -> str:
    """Which constraint set an unconverged NLP could not meet, in words."""
    if not np.all(np.isfinite(result.state)) or not np.isfinite(result.final_time):
        return "the iterate holds invalid numbers (NaN or inf)"
    nodes = [leg.nodes for leg in result.legs] if result.legs else None
    d = np.abs(tr.heun_defects(problem, result.leg_durations, result.state, result.control,
                               nodes))
    k, i = np.unravel_index(int(np.argmax(d)), d.shape)
    what = ("the dynamics (Heun defects) could not be met between the fixed initial and "
            "final states within the thrust bounds" if result.status == "infeasible" else
            "the dynamics (Heun defects) are not yet met")
    return (f"{what}: largest defect {d[k, i]:.3g} in {STATE_NAMES[i]} on interval {k} "
            f"(t = {result.time[k]:.3f} s)")


class _ColdRun(NamedTuple):
    """One cold start solved on the first grid (what a worker hands back)."""

    report: SolveReport
    iterate: tr.Iterate
    wall_time: float


def _solve_cold(compiled, start) -> _ColdRun:
    compiled.initialise(start.leg_durations, start.state, start.control)
    t0 = time.perf_counter()
    report = compiled.solve(warm_start=False, feasible=start.feasible)
    return _ColdRun(report, compiled.extract(), time.perf_counter() - t0)


def _solve_cold_quietly(compiled, start) -> _ColdRun:
    compiled.monitor = None  # a worker process: no live iteration line
    return _solve_cold(compiled, start)


def _cold_level(compiled, N, starts, say, jobs=1):
    """Solve from every candidate start; the converged one with the smallest T wins.

    The starts are independent and deterministic: with ``jobs`` != 1 they are solved
    in forked processes (:func:`auvplan.numerics.parallel.map_forked`), with the same results
    as in one process.

    Returns
    -------
    stats : LevelStats
        With one :class:`~auvplan.methods.result.StartOutcome` per start and the winner's name.
    best : transcription.Iterate
        The winner's solution (also loaded into ``compiled``); with no converged
        start, the first start's.
    """
    for start in starts:
        say(f"N = {N}: cold start '{start.name}' from T = {start.final_time:.4g} s")
    if workers(jobs, len(starts)) > 1:
        runs = map_forked(functools.partial(_solve_cold_quietly, compiled), starts, jobs)
    else:
        runs = [_solve_cold(compiled, start) for start in starts]
    best, best_outcome, best_report = None, None, None
    outcomes = []
    times = {}
    total_iters = 0
    for start, run in zip(starts, runs):
        report, sol = run.report, run.iterate
        total_iters += report.iterations
        for k, v in report.times.items():
            times[k] = times.get(k, 0.0) + v
        outcome = StartOutcome(name=start.name, initial_time=float(start.final_time),
                               status=report.status, final_time=sol.final_time,
                               iterations=report.iterations, wall_time=run.wall_time)
        outcomes.append(outcome)
        say(f"N = {N}: start '{start.name}': {report.status}, T = {sol.final_time:.6f} s, "
            f"{report.iterations} iterations")
        better = best is None or (report.converged and (
            not best_report.converged or report.objective < best_report.objective - 1e-9))
        if better:
            best, best_outcome, best_report = sol, outcome, report
    status = best_report.status
    if not best_report.converged and any(o.status == "infeasible" for o in outcomes):
        status = "infeasible"
    stats = LevelStats(nodes=N, status=status, ipopt_status=best_report.ipopt_status,
                       iterations=best_report.iterations, final_time=best.final_time,
                       constraint_violation=best_report.constraint_violation, times=times,
                       iterations_total=total_iters, starts=outcomes,
                       winner=best_outcome.name)
    compiled.initialise(best.durations, best.state, best.control, costate=best.costate,
                        bound_dual=best.bound_dual)  # the compiled NLP holds the winner
    return stats, best
