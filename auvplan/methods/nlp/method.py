"""The NLP method: candidate cold starts on a stable first grid, then refinement with
primal-dual warm starts until the answer stops depending on the grid.

Grids (docs/methods.md, "Grids"): a :class:`~.refinement.RefinementPolicy` gives the
first grid and, after each solved level, the next one or the end of the chain. By
default (``NlpSettings.refine`` unset) the grids come from the vehicle
(:class:`~.refinement.AutomaticRefinement`): the first N keeps h |lambda_max| within
half of Heun's stability bound (:mod:`auvplan.model.stability`) for the estimated
transfer time (:func:`~auvplan.methods.nlp.starts.time_scale`), and levels are refined
until the step is stable for the solved T, the Richardson estimate of the error in T,
|T_N - T_N/2| / 3 (Heun is second order), is at most ``accuracy`` times T, and the
control flown with DOP853 ends within ``flight_tolerance`` of the target. An explicit
``refine`` (or ``--nodes``) is solved as given (:class:`~.refinement.FixedSchedule`),
with a warning for every level that breaks the stability bound.

Smoothing: every warm-started level minimises T plus a small thrust-effort term,
rho E with rho = ``smoothing`` * T_prev and E the mean squared thrust in its ranges
(docs/model.md section 5). On singular arcs the Heun NLP has many near-equivalent
controls, and without the term Ipopt returns thrust that chatters between its bounds at
the grid's own frequency, whose flight error falls only as h^2; with it a level ends
smooth in a few iterations and T moves by a few parts in 10^6. The term's Hessian is
diagonal, so the KKT matrix keeps the steps' pattern. The cold level is solved without
it (on the cold grid a smoothing term can steer a mission into a slower local optimum).

Cold starts (:mod:`.cold`): the first level is solved from every candidate start on
one compiled model; every further level is warm-started, primal and dual, from the
previous one (:func:`~auvplan.methods.nlp.transcription.interpolate`) and solved to
``tol``.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from auvplan.config.loader import STATE_NAMES, Mission, NlpSettings
from auvplan.methods.base import Method, Progress, quiet
from auvplan.methods.nlp import transcription as tr
from auvplan.methods.nlp.backends import get_backend
from auvplan.methods.nlp.cold import (  # noqa: F401 (the method's public names)
    COLD_OPTIONS,
    COLD_TIME_FLOOR,
    COLD_TOL,
    ColdContext,
    candidates,
    first_level,
    stop_and_go,
)
from auvplan.methods.nlp.interface import Compiled
from auvplan.methods.nlp.refinement import (  # noqa: F401 (the method's public names)
    COLD_MARGIN,
    MAX_FACTOR,
    REFINE_FACTOR,
    RefinementPolicy,
    policy_for,
)
from auvplan.methods.nlp.starts import leg_times, straight_line, time_scale  # noqa: F401
from auvplan.methods.result import CONVERGED, NOT_SOLVED, Leg, LevelStats, NlpResult, Result
from auvplan.model.legs import Nodes
from auvplan.model.problem import Problem
from auvplan.model.reach import legs_unreachable
from auvplan.model.stability import Stiffness, stiffness
from auvplan.model.structure import switching_structure
from auvplan.model.vehicle import VehicleModel
from auvplan.numerics.flight import STATE_TOLERANCE, dense_violation, fly_legs, limit_phrase

__all__ = ["NlpMethod", "solve_nlp", "ipopt_options", "time_scale", "straight_line",
           "flight_error", "time_slack"]


def ipopt_options(settings: NlpSettings) -> dict:
    """The Ipopt options of the settings (backend defaults are merged under them)."""
    opts = {"tol": settings.tol, "max_iter": settings.max_iter}
    if settings.time_limit is not None:
        opts["max_wall_time"] = float(settings.time_limit)
    opts.update(settings.ipopt)
    return opts


def iteration_monitor(progress: Progress | None) -> Callable | None:
    """Ipopt's live iteration line: a progress object's optional ``iteration(label,
    iteration, objective, infeasibility)`` method (the command line's).
    """
    return getattr(progress, "iteration", None)


class NlpMethod(Method):
    """The discretised NLP (module docstring).

    Parameters
    ----------
    plan : Result, optional
        A plan of the same mission to start from (the ``plan`` candidate).
    default_starts_too : bool
        With a plan: also try the default candidates (else the plan alone).
    first_level_only : bool
        Stop after the first level whose step is stable for its solved T (the STPP
        warm start needs the switching structure, not the last digit of T).
    """

    name = "nlp"

    def __init__(self, plan: Result | None = None, default_starts_too: bool = True,
                 first_level_only: bool = False):
        self.plan = plan
        self.default_starts_too = default_starts_too
        self.first_level_only = first_level_only

    def solve(self, problem: Problem, settings: NlpSettings | None = None,
              progress: Progress | None = None) -> NlpResult:
        """Solve the discretised problem on the policy's grids.

        Parameters
        ----------
        problem : Problem
        settings : NlpSettings, optional
            Defaults to the mission's ``nlp`` section.
        progress : callable, optional
            Called as ``progress(message)`` at each stage.

        Returns
        -------
        NlpResult
            With the status of the last level reached. Refinement stops at the first
            level that does not converge; its (unconverged) point is what the result
            holds. A mission whose final-time bound is below its minimum time is
            ``infeasible``, with the minimum time in ``diagnosis``.
        """
        settings = settings or problem.require_mission().nlp
        result = _Chain(problem, settings, progress, self).run()
        if not result.converged and math.isfinite(problem.final_time_bounds[1]):
            _explain_final_time(problem, settings, result, progress)
        if problem.mission is not None:
            result.mission = problem.mission
            result.inputs = problem.mission.inputs
        return result


def _explain_final_time(problem: Problem, settings: NlpSettings, result: NlpResult,
                        progress: Progress | None) -> None:
    """An NLP with a final-time bound that did not converge: when the mission's
    minimum time (solved on the first stable grid) is above the bound, that is the
    reason, and the mission is infeasible as posed (docs/methods.md, "Missions that
    cannot be flown").
    """
    say = progress or quiet
    lo, hi = problem.final_time_bounds
    say(f"the NLP with T <= {hi:g} s did not converge: solving for the minimum time")
    fastest = _Chain(problem.minimum_time(), settings, progress,
                     NlpMethod(first_level_only=True)).run()
    if not fastest.converged:
        return
    T_min = fastest.final_time / (1 + time_slack(fastest))  # below the continuous T_min
    if T_min > hi:
        bound = f"final_time {hi:g} s" if lo == hi else f"final_time at most {hi:g} s"
        result.status = "infeasible"
        result.diagnosis = (f"{bound}: the minimum time of this mission is "
                            f"{fastest.final_time:.2f} s")


class _Chain:
    """One NLP solve: the first level from cold starts, then warm-started levels on
    the grids of the refinement policy.
    """

    def __init__(self, problem: Problem, settings: NlpSettings, progress: Progress | None,
                 method: NlpMethod):
        self.problem, self.settings, self.method = problem, settings, method
        self.say = progress or quiet
        self.monitor = iteration_monitor(progress)
        self.backend = get_backend(settings.solver)
        self.options = ipopt_options(settings)
        self.t_start = time.perf_counter()
        self.vehicle = isinstance(problem.model, VehicleModel) and len(problem.chiT) == 12
        self.stiff: Stiffness | None = stiffness(problem) if self.vehicle else None
        self.warnings: list[str] = []
        self.policy: RefinementPolicy = policy_for(settings, self.stiff, self.warn,
                                                   method.first_level_only)
        self.levels: list[LevelStats] = []
        self.iterates: list[tr.Iterate] = []
        self.costates: dict = {}

    def warn(self, message: str) -> None:
        """Record a warning of the solve and say it ("" is none)."""
        if message:
            self.warnings.append(message)
            self.say(f"warning: {message}")

    def estimates(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The legs' estimated durations (s), within the final-time bounds, and those of
        the given plan (None without one).
        """
        problem, plan, method = self.problem, self.method.plan, self.method
        T_legs = leg_times(problem)            # the legs' estimated durations, s
        T_est = (plan.final_time if plan is not None and not method.default_starts_too
                 else float(T_legs.sum()))
        T_lo, T_hi = problem.final_time_bounds
        T_est = (min(max(T_est, T_lo), T_hi) if not problem.energy_weight
                 else (T_hi if math.isfinite(T_hi) else max(T_est, T_lo)))
        T_legs = T_legs * (T_est / T_legs.sum())
        T_plan = None
        if plan is not None and len(plan.legs) == problem.legs:
            T_plan = plan.leg_durations
            if not method.default_starts_too:
                T_legs = T_plan
        elif plan is not None:
            T_plan = T_legs * (plan.final_time / T_est)
        return T_legs, T_plan

    def run(self) -> NlpResult:
        """The chain of levels, and its result."""
        reason = legs_unreachable(self.problem) if self.vehicle else ""
        if reason:
            self.say(f"infeasible before any solve: {reason}")
            return self._unsolved("infeasible", reason)
        T_legs, T_plan = self.estimates()
        nodes: Nodes | None = self.policy.first_grid(T_legs, T_plan)
        previous = None
        while nodes is not None:
            t_level = time.perf_counter()
            if previous is None:
                stats, previous, compiled = self._first_level(nodes, T_legs)
            else:
                stats, previous, compiled = self._warm_level(nodes, previous)
            if not self._record(stats, nodes, previous, compiled, t_level):
                break
            nodes = self.policy.next_grid(self.levels, previous.durations)
        assert previous is not None
        return self._result(previous)

    def _first_level(self, nodes: Nodes,
                     T_legs: np.ndarray) -> tuple[LevelStats, tr.Iterate, Compiled]:
        method = self.method
        ctx = ColdContext(self.problem, self.backend, self.options, self.settings, T_legs,
                          method.plan, method.default_starts_too, self.say, self.monitor,
                          self._solve_leg)
        level = first_level(ctx, nodes, polish=self.policy.polish_first)
        return level.stats, level.best, level.compiled

    def _solve_leg(self, leg: Problem) -> NlpResult:
        """A leg alone on its first stable grid (the stop-and-go start)."""
        return _Chain(leg, self.settings, None, NlpMethod(first_level_only=True)).run()

    def _warm_level(self, nodes: Nodes,
                    previous: tr.Iterate) -> tuple[LevelStats, tr.Iterate, Compiled]:
        """A level warm-started, primal and dual, from the previous one, with the
        smoothing term (docs/model.md section 5).
        """
        N = sum(nodes)
        rho = self.settings.smoothing * previous.final_time
        compiled = self.backend.compile(self.problem, nodes, self.options, smoothing=rho)
        compiled.monitor = self.monitor
        chi_n, tau_n, lam_n, z_n = tr.interpolate(previous, nodes)
        compiled.initialise(previous.durations, chi_n, tau_n, lam_n, z_n)
        self.say(f"N = {N}: warm start from T = {previous.final_time:.6f}")
        report = compiled.solve(warm_start=True)
        it = compiled.extract()
        stats = LevelStats(nodes=N, status=report.status, ipopt_status=report.ipopt_status,
                           iterations=report.iterations, final_time=it.final_time,
                           constraint_violation=report.constraint_violation,
                           times=dict(report.times), iterations_total=report.iterations,
                           warm_start=True, smoothing=rho,
                           smoothing_cost=rho * tr.Effort.of(self.problem).value(it.control))
        return stats, it, compiled

    def _record(self, stats: LevelStats, nodes: Nodes, it: tr.Iterate, compiled: Compiled,
                t_level: float) -> bool:
        """Keep a solved level with its error estimates; False where it did not
        converge (the chain stops there).
        """
        N = sum(nodes)
        stats.leg_nodes = tuple(nodes)
        for key, value in compiled.setup_times.items():
            stats.times[key] = stats.times.get(key, 0.0) + value
        self.levels.append(stats)
        self.iterates.append(it)
        self.costates[N] = (it.final_time, it.costate)
        if stats.status not in CONVERGED:
            stats.times["total"] = time.perf_counter() - t_level
            self.say(f"N = {N}: {stats.status} after {stats.iterations} iterations")
            return False
        if self.stiff is not None:
            stats.step_ratio = _step_ratio(self.stiff, it.durations, nodes)
        if len(self.levels) > 1:
            stats.time_error = self._richardson()
        if self.policy.flies_levels:
            stats.flight_error = flight_error(self.problem, it.time, it.control, nodes)
        stats.times["total"] = time.perf_counter() - t_level
        self.say(f"N = {N}: {stats.status}, T = {it.final_time:.6f} s, {stats.iterations} "
                 f"iterations, {stats.times['total']:.1f} s" + _level_note(stats))
        return True

    def _richardson(self) -> float:
        """The Richardson estimate of the relative error in T of the last level (of J
        for an objective other than T), Heun being second order.
        """
        last, prev = self.levels[-1], self.levels[-2]
        r2 = (last.nodes / prev.nodes) ** 2
        if self.problem.is_time_optimal:
            return abs(last.final_time - prev.final_time) / (r2 - 1) / last.final_time
        J, J_prev = (_plain_objective(self.problem, it) for it in self.iterates[-2:][::-1])
        return abs(J - J_prev) / (r2 - 1) / max(abs(J), 1e-12)

    def _result(self, final: tr.Iterate) -> NlpResult:
        problem, last = self.problem, self.levels[-1]
        result = NlpResult(
            status=last.status, final_time=final.final_time, time=final.time,
            state=final.state, control=final.control, costate=final.costate,
            levels=self.levels, solver=self.backend.name,
            wall_time=time.perf_counter() - self.t_start, options=self.options)
        result.legs = _legs(problem, final)
        result.level_costates = self.costates
        result.warnings = self.warnings
        result.start = self.levels[0].winner
        result.stiffness = self.stiff.rate if self.stiff is not None else float("nan")
        if final.control.size:
            result.energy = problem.energy(np.diff(final.time), final.control)
        result.structure = switching_structure(result.time, final.control, problem.tau_min,
                                               problem.tau_max,
                                               control_names=problem.control_names)
        if result.converged and problem.path_limited:
            _check_limits(problem, result, self.warn)
        if not result.converged:
            result.diagnosis = diagnose(problem, result)
        return result

    def _unsolved(self, status: str, reason: str) -> NlpResult:
        """An NLP result without a solve (a mission found unreachable beforehand)."""
        problem = self.problem
        N = problem.legs
        line = straight_line(problem, (1,) * N)
        result = NlpResult(
            status=status, final_time=float("nan"), time=np.linspace(0.0, 1.0, N + 1),
            state=line, control=np.zeros((N, len(problem.tau_min))),
            costate=np.full((N, len(problem.chi0)), np.nan),
            levels=[LevelStats(nodes=0, status=status, ipopt_status=NOT_SOLVED,
                               iterations=0, final_time=float("nan"),
                               constraint_violation=float("nan"))],
            solver=self.backend.name, wall_time=time.perf_counter() - self.t_start,
            options=self.options)
        result.diagnosis = reason
        result.warnings = self.warnings
        result.stiffness = self.stiff.rate if self.stiff is not None else float("nan")
        return result


def solve_nlp(mission: Mission, settings: NlpSettings | None = None,
              progress: Progress | None = None, plan: Result | None = None,
              default_starts_too: bool = True, first_level_only: bool = False) -> NlpResult:
    """The NLP of a mission: :meth:`NlpMethod.solve` on its :class:`Problem` (the
    parameters as there).
    """
    return NlpMethod(plan, default_starts_too, first_level_only).solve(
        Problem.from_mission(mission), settings or mission.nlp, progress)


#: Relative discretisation error assumed for an NLP without an estimate of its own
#: (explicit grids of a single level).
DEFAULT_TIME_SLACK = 1e-3


def time_slack(result: NlpResult) -> float:
    """How far above the continuous optimum the NLP's T may lie, relative: twice the
    Richardson estimate of its last level (:data:`DEFAULT_TIME_SLACK` without one),
    and at least 1e-4, plus the cost of the smoothing term over T (what the term may
    have traded T for: measured below it, docs/model.md section 5).
    """
    if not result.levels:
        return DEFAULT_TIME_SLACK
    last = result.levels[-1]
    est = last.time_error
    slack = max(2 * est, 1e-4) if est == est else DEFAULT_TIME_SLACK
    return slack + last.smoothing_cost / result.final_time


def leg_misses(problem: Problem, time: np.ndarray, control: np.ndarray,
               nodes: Sequence[int] | None = None) -> np.ndarray:
    """How far the piecewise-constant control on the grid ``time`` (N + 1,), flown
    with DOP853 from chi_0, misses the end of every leg (``nodes`` intervals each,
    default one leg): the waypoints (:meth:`~auvplan.model.problem.Problem.waypoint_miss`)
    and max |chi(T) - chi_T| (what ``auvplan verify`` measures), shape (legs,), in
    the state's units.
    """
    segments = [(d, u, u) for d, u in zip(np.diff(time), control, strict=True)]
    ends = np.cumsum(nodes) if nodes is not None else [len(segments)]
    states = fly_legs(problem.model, segments, problem.chi0, ends, rtol=1e-9, atol=1e-10,
                      compiled=isinstance(problem.model, VehicleModel))
    terminal = float(np.max(np.abs(states[-1][:len(problem.chiT)] - problem.chiT)))
    inner = (problem.waypoint_miss(states[:-1]) if len(ends) > 1 else np.zeros(0))
    return np.append(inner, terminal)


def flight_error(problem: Problem, time: np.ndarray, control: np.ndarray,
                 nodes: Sequence[int] | None = None) -> float:
    """The largest of :func:`leg_misses`: the flown control's worst miss of a waypoint
    or of the final state.
    """
    return float(np.max(leg_misses(problem, time, control, nodes)))




def _plain_objective(problem, it: tr.Iterate) -> float:
    """J = a T + b E of a level's solution (without the smoothing term)."""
    return (problem.time_weight * it.final_time
            + problem.energy_weight * problem.energy(np.diff(it.time), it.control))


def _step_ratio(stiff, durations, nodes) -> float:
    """h |lambda_max| / 2 of the coarsest leg (at most the margin on a stable grid)."""
    return max(stiff.step_ratio(T, n) for T, n in zip(durations, nodes))


def _legs(problem, it: tr.Iterate) -> list:
    """The :class:`~auvplan.methods.result.Leg` records of a solution: start, duration, grid
    and how far its re-flown control misses each leg's end (:func:`leg_misses`).
    """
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
    obey the limits; between them the flight strays by up to its flight error).
    """
    broken, name, _ = dense_violation(problem, result.segments(), problem.chi0,
                                      compiled=True)
    result.state_violation = broken
    if broken > STATE_TOLERANCE["nlp"]:
        warn(f"the flown control breaks {limit_phrase(name)} by {broken:.2g} "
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


def diagnose(problem, result: NlpResult) -> str:
    """Which constraint set an unconverged NLP could not meet, in words: a leg against a
    current faster than the vehicle (:func:`auvplan.model.reach.hopeless_legs`), or the
    largest defect left.
    """
    from auvplan.model.reach import hopeless_legs

    if (physical := hopeless_legs(problem)):
        return f"likely hopeless: {physical}"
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
