"""The NLP method: cold starts on the first grid, then refinement with warm starts.

Initialisation without a user guess: from zero thrust and the straight line between
the boundary states, a single initial T can end in a poor local optimum (measured on
the paper mission at N = 100: T0 = 20 s converges near 20.2 s, while 10, 15 or 25 s
give 12.4552 s), and a good T0 depends on the vehicle and the mission. So the first
level is solved from several T0, multiples of a physical time scale
(:func:`time_scale`) unless ``NlpSettings.initial_times`` gives them (one
compilation, several Ipopt runs), and the best converged solution is kept. Every further level is warm-started, primal and dual, from
the previous one (:func:`~auvplan.nlp.transcription.interpolate`).
"""
from __future__ import annotations

import time

import numpy as np

from ..config import Mission, NlpSettings
from ..problem import Problem
from ..result import LevelStats, NlpResult
from ..structure import switching_structure
from . import transcription as tr
from .backends import get_backend


def _options(settings: NlpSettings) -> dict:
    opts = {"tol": settings.tol, "max_iter": settings.max_iter}
    if settings.time_limit is not None:
        opts["max_wall_time"] = float(settings.time_limit)
    opts.update(settings.ipopt)
    return opts


#: Multiples of :func:`time_scale` tried as initial T when ``initial_times`` is not set.
TIME_FACTORS = (0.6, 0.9, 1.5)


def time_scale(problem: Problem) -> float:
    """A physical estimate of the transfer time, s.

    For each degree of freedom separately: the steady speed v at full thrust F against
    the damping (|X_u| v + |X_uu| v^2 = F), the distance d at that speed, plus the time
    M_ii v / F to reach it and to lose it again; the largest over the six. It ignores
    coupling, so the optimum can be shorter (the paper mission: estimate 17.0 s,
    optimum 12.44 s), but it sets the scale of the cold starts for any vehicle.
    """
    v = problem.model.vehicle
    delta = problem.chiT[:6] - problem.chi0[:6]
    times = [1.0]
    for i in range(6):
        d = abs(delta[i])
        if d == 0.0:
            continue
        F = problem.tau_max[i] if delta[i] > 0 else -problem.tau_min[i]
        if F <= 0.0:
            continue
        c1, c2 = abs(v.damping_linear[i]), abs(v.damping_quadratic[i])
        speed = (F / c1 if c1 else np.inf) if c2 == 0 else (
            (-c1 + np.sqrt(c1 * c1 + 4 * c2 * F)) / (2 * c2))
        if np.isfinite(speed):
            times.append(d / speed + problem.model.M[i, i] * speed / F)
    return float(max(times))


def initial_times(problem: Problem, settings: NlpSettings) -> tuple:
    """The initial final times of the cold starts: the settings' or the automatic ones."""
    if settings.initial_times:
        return tuple(settings.initial_times)
    scale = time_scale(problem)
    return tuple(round(f * scale, 3) for f in TIME_FACTORS)


def straight_line(problem: Problem, N: int) -> np.ndarray:
    """The states on the straight line from chi_0 to chi_T, shape (N + 1, 12)."""
    s = np.linspace(0.0, 1.0, N + 1)[:, None]
    return problem.chi0 + s * (problem.chiT - problem.chi0)


def solve_nlp(mission: Mission, settings: NlpSettings | None = None,
              progress=None, sharing: str = "expression") -> NlpResult:
    """Solve the discretised time-optimal problem of a mission.

    Parameters
    ----------
    mission : Mission
    settings : NlpSettings, optional
        Defaults to ``mission.nlp``.
    progress : callable, optional
        Called as ``progress(message)`` at each stage.
    sharing : {"expression", "variable"}
        How k1 is shared (:func:`~auvplan.nlp.transcription.build_model`).

    Returns
    -------
    NlpResult
        With the status of the last level reached. Refinement stops at the first level
        that does not converge; its (unconverged) point is what the result holds.
    """
    settings = settings or mission.nlp
    result = solve_problem(Problem.from_mission(mission), settings, progress, sharing)
    result.mission_yaml, result.mission_name = mission.to_yaml(), mission.name
    result.inputs = mission.inputs
    return result


def solve_problem(problem, settings: NlpSettings, progress=None,
                  sharing: str = "expression") -> NlpResult:
    """:func:`solve_nlp` for a :class:`~auvplan.problem.Problem` (or any object with
    ``rhs``, ``chi0``, ``chiT``, ``tau_min``, ``tau_max`` and ``model.rhs_array``)."""
    backend = get_backend(settings.solver)
    options = _options(settings)
    say = progress or (lambda msg: None)
    t_start = time.perf_counter()
    levels = []
    level_costates = {}
    previous = None
    for N in settings.refine:
        t_level = time.perf_counter()
        t0 = time.perf_counter()
        model = tr.build_model(problem, N, sharing)
        build = time.perf_counter() - t0
        compiled = backend.compile(model, options)
        compiled.monitor = getattr(progress, "iteration", None)
        if previous is None:
            stats, previous = _cold_level(problem, model, compiled, N, settings, say)
        else:
            T, chi, tau, lam, z = previous
            chi_n, tau_n, lam_n, z_n = tr.interpolate(T, chi, tau, lam, z, N)
            tr.initialise(model, T, chi_n, tau_n, lam_n, z_n)
            say(f"N = {N}: warm start from T = {T:.6f}")
            report = compiled.solve(warm_start=True)
            previous = tr.extract(model)
            stats = LevelStats(nodes=N, status=report.status,
                               ipopt_status=report.ipopt_status,
                               iterations=report.iterations, final_time=previous[0],
                               constraint_violation=report.constraint_violation,
                               times=dict(report.times), iterations_total=report.iterations,
                               warm_start=True)
        stats.times["build"] = build
        stats.times["total"] = time.perf_counter() - t_level
        levels.append(stats)
        say(f"N = {N}: {stats.status}, T = {stats.final_time:.6f} s, "
            f"{stats.iterations} iterations, {stats.times['total']:.1f} s")
        level_costates[N] = (previous[0], previous[3])
        if stats.status not in ("optimal", "acceptable"):
            break
    T, chi, tau, lam, _ = previous
    N = tau.shape[0]
    last = levels[-1]
    result = NlpResult(
        status=last.status, final_time=T, time=np.linspace(0.0, T, N + 1), state=chi,
        control=tau, costate=lam, levels=levels, solver=backend.name,
        wall_time=time.perf_counter() - t_start, options=options)
    result.level_costates = level_costates
    result.structure = switching_structure(result.time, tau, problem.tau_min, problem.tau_max)
    if not result.converged:
        result.diagnosis = diagnose(problem, result)
    return result


def diagnose(problem: Problem, result: NlpResult) -> str:
    """Which constraint set an unconverged NLP could not meet, in words."""
    from ..config import STATE_NAMES

    if not np.all(np.isfinite(result.state)) or not np.isfinite(result.final_time):
        return "the iterate holds invalid numbers (NaN or inf)"
    d = np.abs(tr.heun_defects(problem, result.final_time, result.state, result.control))
    k, i = np.unravel_index(int(np.argmax(d)), d.shape)
    what = ("the dynamics (Heun defects) could not be met between the fixed initial and "
            "final states within the thrust bounds" if result.status == "infeasible" else
            "the dynamics (Heun defects) are not yet met")
    return (f"{what}: largest defect {d[k, i]:.3g} in {STATE_NAMES[i]} on interval {k} "
            f"(t = {result.time[k]:.3f} s)")


def _cold_level(problem, model, compiled, N, settings, say):
    """Solve from every initial T, keep the best converged point (else the last)."""
    chi0 = straight_line(problem, N)
    tau0 = np.zeros((N, len(problem.tau_min)))
    best = None
    starts = []
    times = {}
    total_iters = 0
    for T0 in initial_times(problem, settings):
        tr.initialise(model, T0, chi0, tau0)
        say(f"N = {N}: cold start from T = {T0:g} s")
        report = compiled.solve(warm_start=False)
        total_iters += report.iterations
        for k, v in report.times.items():
            times[k] = times.get(k, 0.0) + v
        sol = tr.extract(model)
        starts.append({"initial_time": T0, "status": report.status,
                       "final_time": sol[0], "iterations": report.iterations})
        better = best is None or (report.converged and (not best[0].converged
                                                         or sol[0] < best[1][0]))
        if better:
            best = (report, sol)
    report, sol = best
    stats = LevelStats(nodes=N, status=report.status, ipopt_status=report.ipopt_status,
                       iterations=report.iterations, final_time=sol[0],
                       constraint_violation=report.constraint_violation, times=times,
                       iterations_total=total_iters, starts=starts)
    tr.initialise(model, *sol[:3], costate=sol[3], bound_dual=sol[4])  # model holds the best
    return stats, sol
