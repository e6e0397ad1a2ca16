"""The NLP's first level: candidate cold starts on one compiled model
(docs/methods.md, "Cold starts").

Every candidate of :mod:`.starts` is solved on the first grid, each capped at
``start_max_iter`` Ipopt iterations, to Ipopt's tolerance :data:`COLD_TOL`, with T at
least :data:`COLD_TIME_FLOOR` times its estimate and Ipopt's barrier kept above their
infeasibility (:data:`COLD_OPTIONS`); the converged candidate with the smallest T wins
(the first in order on a tie). A grid of one level is then polished to ``tol`` on
itself, warm-started primal-dual.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from auvplan.config.loader import NlpSettings
from auvplan.methods.base import Progress
from auvplan.methods.nlp import transcription as tr
from auvplan.methods.nlp.interface import Backend, Compiled
from auvplan.methods.nlp.starts import Start, default_starts, plan_start
from auvplan.methods.result import CONVERGED, LevelStats, NlpResult, Result, StartOutcome
from auvplan.model.legs import leg_nodes
from auvplan.model.problem import Problem
from auvplan.numerics.parallel import map_forked, workers
from auvplan.solvers.ipopt import SolveReport

#: Ipopt options of the cold starts (user options override them). A degenerate start
#: can drive Ipopt's Hessian regularisation up to 1e15 with many factorisations per
#: iteration; capped at 1e8, such a start simply fails its iterations quickly.
#: Ipopt's barrier safeguard (``adaptive_mu_safeguard_factor``) is not used: with it
#: the Ipopt of cyipopt-wheels gives different iterates from the same start in one
#: process (docs/methods.md, "Cold starts").
COLD_OPTIONS = {"max_hessian_perturbation": 1e8}
#: Ipopt's ``tol`` of the cold starts (the winner is then polished to ``tol``): the
#: tolerance 1e-4 decides the basin, and the iterations from there to 1e-8 without the
#: smoothing term wander along the singular arcs (docs/performance.md).
COLD_TOL = 1e-4
#: Lower bound on T of the cold starts, times the estimated T: without it the first
#: iterations of a cold start shrink T to a fraction of any feasible value and the
#: restoration phase then lands far above the optimum (docs/performance.md). A winner
#: on the floor is solved again without it.
COLD_TIME_FLOOR = 0.5


@dataclass
class ColdLevel:
    """The first level's outcome."""

    #: The starts' outcomes (at the loose tolerance) and the winner's name; the status
    #: and iterations of the winner, or of the polish; ``iterations_total`` of all.
    stats: LevelStats
    #: The winner's solution (of the polish, where there is one).
    best: tr.Iterate
    #: The NLP holding ``best``.
    compiled: Compiled


@dataclass
class ColdContext:
    """What the first level needs besides its grid."""

    problem: Problem
    backend: Backend
    options: dict                     # Ipopt options of the chain
    settings: NlpSettings
    T_legs: np.ndarray                # the legs' estimated durations, s
    plan: Result | None               # a plan to start from
    default_starts_too: bool          # with a plan: the default candidates too
    say: Progress
    monitor: Callable | None          # Ipopt's live iteration line
    solve_leg: Callable[[Problem], NlpResult]   # a leg alone (the stop-and-go start)


def candidates(ctx: ColdContext, nodes: Sequence[int]) -> list[Start]:
    """The cold starts on the grid ``nodes`` (per leg); ``initial_times`` scale the
    legs' estimated durations to each T0 given.
    """
    problem, settings, plan = ctx.problem, ctx.settings, ctx.plan
    out = []
    if plan is not None:
        out.append(plan_start(problem, plan, nodes))
    if problem.legs > 1 and (plan is None or ctx.default_starts_too):
        start = stop_and_go(problem, nodes, ctx.solve_leg)
        if start is not None:
            out.append(start)
    if plan is None or ctx.default_starts_too:
        T_est = float(np.sum(ctx.T_legs))
        times = settings.initial_times or (T_est,)
        for T0 in times:
            starts = default_starts(problem, nodes, np.asarray(ctx.T_legs) * (T0 / T_est))
            if settings.starts:  # those named in nlp.starts; the line where none applies
                starts = [s for s in starts if s.name in settings.starts] or starts[:1]
            if len(times) > 1:  # name the start by its T0 too
                starts = [dataclasses.replace(s, name=f"{s.name}@{T0:g}") for s in starts]
            out.extend(starts)
    return out


def time_floor(problem: Problem, T_est: float) -> Problem:
    """The problem with T >= :data:`COLD_TIME_FLOOR` T_est for the cold starts (the
    problem itself where a floor does not apply: waypoints, a cost other than T, a
    bound of its own at least as high).
    """
    if problem.legs > 1 or not problem.is_time_optimal:
        return problem
    lo, hi = problem.final_time_bounds
    floor = COLD_TIME_FLOOR * T_est
    if not math.isfinite(T_est) or floor <= lo or floor >= hi:
        return problem
    return dataclasses.replace(problem, final_time_bounds=(floor, hi))


def _cold_options(ctx: ColdContext) -> dict:
    cold = dict(COLD_OPTIONS, **ctx.options)
    cold["max_iter"] = min(ctx.settings.max_iter, ctx.settings.start_max_iter)
    cold["tol"] = max(float(ctx.options.get("tol", COLD_TOL)), COLD_TOL)
    return cold


def first_level(ctx: ColdContext, nodes: Sequence[int], polish: bool = False) -> ColdLevel:
    """The first grid: every candidate start to Ipopt's tolerance :data:`COLD_TOL`
    with T floored (:func:`time_floor`); with ``polish`` (a grid of one level) the
    winner is then solved to ``tol`` on the same grid, warm-started primal-dual,
    without the floor (docs/methods.md, "Cold starts"). A winner that ends on the
    floor means the floor was wrong for this mission: the starts are solved again
    without it.
    """
    problem, say = ctx.problem, ctx.say
    N = sum(nodes)
    cold = _cold_options(ctx)
    floored = time_floor(problem, float(np.sum(ctx.T_legs)))
    starts = candidates(ctx, nodes)
    # with waypoints the feasible starts first (a given plan, stop-and-go), the line
    # and tilted ones only if none of them converges (docs/methods.md, "Waypoints")
    feasible = ("plan", "stop-and-go")
    first = ([s for s in starts if s.name in feasible]
             if any(s.name == "stop-and-go" for s in starts) else starts)
    rest = [s for s in starts if all(s is not f for f in first)]
    spent = 0   # iterations of starts solved again without the floor
    while True:
        compiled = ctx.backend.compile(floored, nodes, cold)
        compiled.monitor = ctx.monitor
        stats, best = cold_level(compiled, N, first, say, ctx.settings.jobs)
        if stats.status not in CONVERGED and rest:
            outcomes, spent_first = stats.starts, stats.iterations_total
            stats, best = cold_level(compiled, N, rest, say, ctx.settings.jobs)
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
        return ColdLevel(stats, best, compiled)
    return _polish(ctx, nodes, ColdLevel(stats, best, compiled))


def _polish(ctx: ColdContext, nodes: Sequence[int], level: ColdLevel) -> ColdLevel:
    """The cold winner solved to ``tol`` on its grid, without the floor."""
    stats, best = level.stats, level.best
    N = sum(nodes)
    times = dict(stats.times)
    for key, value in level.compiled.setup_times.items():  # the polish's: by the caller
        times[key] = times.get(key, 0.0) + value
    compiled = ctx.backend.compile(ctx.problem, nodes, ctx.options)
    compiled.monitor = ctx.monitor
    compiled.initialise(best.durations, best.state, best.control, costate=best.costate,
                        bound_dual=best.bound_dual)
    ctx.say(f"N = {N}: '{stats.winner}' polished from T = {best.final_time:.6f}")
    report = compiled.solve(warm_start=True)
    polished = compiled.extract()
    for key, value in report.times.items():
        times[key] = times.get(key, 0.0) + value
    stats = dataclasses.replace(
        stats, status=report.status, ipopt_status=report.ipopt_status,
        iterations=report.iterations, final_time=polished.final_time,
        constraint_violation=report.constraint_violation, times=times,
        iterations_total=stats.iterations_total + report.iterations)
    return ColdLevel(stats, polished, compiled)


def stop_and_go(problem: Problem, N: Sequence[int],
                solve_leg: Callable[[Problem], NlpResult]) -> Start | None:
    """The ``stop-and-go`` start of a problem with waypoints (docs/methods.md,
    "Waypoints"): every leg solved on its own (``solve_leg``, on its first stable
    grid), from rest at one junction guess
    (:meth:`~auvplan.model.problem.Problem.junctions`: the waypoint's components, the
    free ones interpolated) to rest at the next, and the legs' solutions laid end to
    end on the grid N. It meets every waypoint, so Ipopt starts the whole mission from
    a feasible plan and trades the stops away. None if a leg does not converge.

    The dynamics do not depend on the position (docs/model.md: g(eta) depends on the
    attitude, the current is uniform), so without limits on x, y and z a leg is solved
    once per displacement and end states, and repeated legs (a lawnmower's lanes)
    reuse it, shifted.
    """
    ends = problem.junctions()
    nodes = leg_nodes(problem, N)
    shift = not np.any(np.isfinite(problem.chi_min[:3]) | np.isfinite(problem.chi_max[:3]))
    solved: dict = {}
    chi, tau, durations = [ends[:1]], [], []
    for k, n in enumerate(nodes):
        a, b = ends[k].copy(), ends[k + 1].copy()
        origin = a[:3].copy() if shift else np.zeros(3)
        a[:3] -= origin
        b[:3] -= origin
        key = (a.tobytes(), b.tobytes())
        if key not in solved:
            leg = problem.leg(a, b)
            solved[key] = (leg, solve_leg(leg))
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


@dataclass
class ColdRun:
    """One cold start solved on the first grid (what a worker hands back)."""

    report: SolveReport
    iterate: tr.Iterate
    wall_time: float


def _solve_cold(compiled: Compiled, start: Start) -> ColdRun:
    compiled.initialise(start.leg_durations, start.state, start.control)
    t0 = time.perf_counter()
    report = compiled.solve(warm_start=False, feasible=start.feasible)
    return ColdRun(report, compiled.extract(), time.perf_counter() - t0)


def _solve_cold_quietly(compiled: Compiled, start: Start) -> ColdRun:
    compiled.monitor = None  # a worker process: no live iteration line
    return _solve_cold(compiled, start)


def cold_level(compiled: Compiled, N: int, starts: Sequence[Start], say: Progress,
               jobs: int = 1) -> tuple[LevelStats, tr.Iterate]:
    """Solve from every candidate start; the converged one with the smallest T wins.

    The starts are independent and deterministic: with ``jobs`` != 1 they are solved
    in forked processes (:func:`auvplan.numerics.parallel.map_forked`), with the same
    results as in one process.

    Returns
    -------
    stats : LevelStats
        With one :class:`~auvplan.methods.result.StartOutcome` per start and the
        winner's name.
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
    times: dict = {}
    total_iters = 0
    for start, run in zip(starts, runs, strict=True):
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
        better = best_report is None or (report.converged and (
            not best_report.converged or report.objective < best_report.objective - 1e-9))
        if better:
            best, best_outcome, best_report = sol, outcome, report
    assert best is not None and best_report is not None and best_outcome is not None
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
