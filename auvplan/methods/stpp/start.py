"""One start of STPP_p, in explicit phases (docs/methods.md, "Search and polish").

1. **Search**: where ``search_rtol`` is above ``rtol``, Ipopt searches with every arc
   integrated to ``search_rtol`` and stops at ``search_tol``.
2. **Polish**: from the search's primal-dual point
   (:data:`auvplan.solvers.ipopt.WARM_START_OPTIONS`) the plan is polished with the
   arcs integrated to ``rtol``, to ``tol``: by Newton's steps where the exact Hessian
   applies (:func:`~.program.exact_applies`; at most :data:`POLISH_MAX_ITER`
   iterations, else again with the limited-memory Hessian), else with the
   limited-memory one.
3. **Exact continuation**: a limited-memory start at ``max_iter``, stalled
   (:func:`~.program.search_stalled`), stopped by a failed step
   (:data:`QUASI_NEWTON_FAILURES`) or at Ipopt's acceptable level goes on from its
   primal-dual point with the exact Hessian, where it applies.

How the start went on is a :class:`Continuation`; what it ended with is a
:class:`StartRecord`.
"""
from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field

import numpy as np

from auvplan.config.loader import StppSettings
from auvplan.methods.result import CONVERGED, StppStartOutcome
from auvplan.methods.stpp.program import (
    _ramp_times,
    _rate_rows,
    _StppExactProblem,
    _StppProblem,
    exact_applies,
    exact_hessian,
    ipopt_options,
    variable_scale,
)
from auvplan.methods.stpp.shooting import (
    ArcSystem,
    InvalidPoint,
    PathSamples,
    Shooting,
    Tolerances,
)
from auvplan.methods.stpp.warmstart import StppStart
from auvplan.model.legs import arcs_per_leg
from auvplan.model.problem import Problem
from auvplan.solvers.ipopt import (
    Bounds,
    IpoptOutcome,
    Multipliers,
    merge_options,
    minimize,
    violation,
)

#: Ipopt statuses of a limited-memory solve stopped by a failed step: continued with
#: the exact Hessian where it applies.
QUASI_NEWTON_FAILURES = ("Error_In_Step_Computation", "Restoration_Failed",
                         "Search_Direction_Becomes_Too_Small")
#: Iterations of a polish by Newton's steps before it is done again with the
#: limited-memory Hessian (a polish starts next to a KKT point).
POLISH_MAX_ITER = 15


class Continuation(enum.Enum):
    """How a start went on after its first phase."""

    #: the search, polished as planned (or a single phase)
    NONE = ""
    #: the search's point polished by Newton's steps
    POLISHED_EXACT = "polished exact"
    #: Newton's polish did not converge; the limited-memory polish ended acceptable
    NEWTON_POLISH_FAILED = "newton polish failed"
    #: the limited-memory Hessian at max_iter, continued exact
    CAP = "cap"
    #: the limited-memory Hessian stalled or stopped by a failed step, continued exact
    FAILED = "failed"
    #: the limited-memory Hessian at Ipopt's acceptable level, continued exact
    ACCEPTABLE = "acceptable"
    #: as ACCEPTABLE, but Newton's steps did not converge: the acceptable point kept
    ACCEPTABLE_NOT_CONVERGED = "acceptable, not converged"


@dataclass
class StartTask:
    """What every start of one STPP_p shares."""

    system: ArcSystem
    problem: Problem
    p: int | tuple[int, ...]          # switches, or switches per leg
    settings: StppSettings
    ramp: float                        # s
    bound: float | None = None         # the dominated bound on the objective


@dataclass
class StartRecord:
    """How one start of STPP_p ended, and the plan it ended with."""

    name: str
    status: str
    ipopt_status: str
    reason: str
    final_time: float                  # s
    objective: float                   # s for minimum time
    durations: np.ndarray              # (p + 1,), s
    thrusts: np.ndarray                # (p + 1, n_u)
    ramps: np.ndarray | None           # ramp durations of a rate-limited vehicle, s
    iterations: int                    # of every phase
    search_iterations: int             # of the search phase (0 without one)
    multipliers: np.ndarray            # of the terminal constraints, (nx,)
    constraint_violation: float        # in the constraints' units
    integrations: int                  # arc integrations of every phase
    continuation: Continuation = Continuation.NONE
    wall_time: float = 0.0             # s
    initial_durations: np.ndarray = field(default_factory=lambda: np.zeros(0))
    initial_thrusts: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def converged(self) -> bool:
        """``optimal`` or ``acceptable``."""
        return self.status in CONVERGED

    def outcome(self) -> StppStartOutcome:
        """The record as written to a result file (``/stpp/starts``)."""
        return StppStartOutcome(name=self.name, status=self.status,
                                ipopt_status=self.ipopt_status, final_time=self.final_time,
                                iterations=self.iterations,
                                constraint_violation=self.constraint_violation,
                                wall_time=self.wall_time, reason=self.reason)


#: Path samples per arc at least, where the plan keeps clear of a seabed or zones: a
#: route that grazes a pile between samples 16 to an arc apart enters it by centimetres
#: (the paper mission with a 0.6 m pile: STPP_3 3.7 cm with 16 and 32; with 64 it
#: holds).
CLEARANCE_SAMPLES = 64


def samples_of(settings, problem) -> int:
    """Path samples per arc: ``stpp.path_samples``, at least CLEARANCE_SAMPLES where the
    mission keeps clear of a seabed or keep-out zones.
    """
    clear = problem.seabed is not None or bool(problem.keep_out)
    return max(int(settings.path_samples), CLEARANCE_SAMPLES if clear else 0)


def path_samples(limits, samples: int, position: bool = False) -> PathSamples | None:
    """The :class:`~.shooting.PathSamples` of state limits (None without any); with
    ``position`` x, y and z are sampled too (the seabed's and the keep-out zones' rows
    are functions of them).
    """
    if limits is None:
        return None
    lo, hi = (np.asarray(a, float) for a in limits)
    limited = np.isfinite(lo) | np.isfinite(hi)
    if position:
        limited[:3] = True
    comps = np.flatnonzero(limited)
    return PathSamples(comps, int(samples)) if len(comps) else None


class _Run:
    """The phases of one start: its shootings, bounds and constraint rows, and Ipopt
    from a point of the previous phase.
    """

    def __init__(self, task: StartTask, start: StppStart):
        system, problem, settings = task.system, task.problem, task.settings
        arcs = arcs_per_leg(problem, task.p)
        self.settings, self.problem, self.start = settings, problem, start
        limits = (problem.chi_min, problem.chi_max)
        path = path_samples(limits, samples_of(settings, problem),
                            position=problem.seabed is not None or bool(problem.keep_out))
        rate = np.asarray(problem.rate_limit, float)
        initial = (np.asarray(problem.initial_thrust, float) if np.any(np.isfinite(rate))
                   else None)   # rate-limited thrusters: the ramps are unknowns
        checkpoints = (np.cumsum(arcs)[:-1] - 1) if len(arcs) > 1 else ()
        switches = sum(arcs) - 1
        lo, hi = problem.tau_min, problem.tau_max
        self.sh = sh = Shooting(system, problem.chi0, switches, task.ramp,
                                Tolerances(settings.rtol, settings.atol), path=path,
                                initial=initial, checkpoints=checkpoints)
        n = sh.n_arcs
        thrusts0 = np.clip(start.thrusts, lo, hi)
        ramps0 = (_ramp_times(initial, thrusts0, rate) if initial is not None else None)
        self.z0 = sh.join(np.maximum(start.durations, 0.0), thrusts0, ramps0)
        self.lb = np.concatenate([np.zeros(n), np.tile(lo, n), np.zeros(sh.n_ramps)])
        self.ub = np.concatenate([np.full(n, np.inf), np.tile(hi, n),
                                  np.full(sh.n_ramps, np.inf)])
        T_lo, T_hi = problem.final_time_bounds
        self.time_row = bool(np.isfinite(T_lo) or np.isfinite(T_hi))
        self.linear, linear_lo = (_rate_rows(sh, initial, rate) if initial is not None
                                  else (None, None))
        # hessian "exact" (docs/methods.md, "Continuation, dominated starts and the
        # Hessian"), where it applies
        self.exact = exact_hessian(settings, problem, task.ramp)
        kind = _StppExactProblem if self.exact else _StppProblem
        self.obj = kind(sh, problem, self.time_row, self.linear)
        # the search phase: the same problem with its arcs integrated to search_rtol
        # (the counters of a phase that did not run stay 0)
        self.search = None
        if settings.search_rtol > settings.rtol:
            self.search = kind(
                Shooting(system, problem.chi0, switches, task.ramp,
                         Tolerances(settings.search_rtol,
                                    settings.atol * settings.search_rtol / settings.rtol),
                         path=path, initial=initial, checkpoints=checkpoints),
                problem, self.time_row, self.linear)
        self.phases = [self.obj] if self.search is None else [self.search, self.obj]
        self.bound = task.bound
        for q in self.phases:
            q.bound = task.bound
        self.newton = not self.exact and exact_applies(problem, task.ramp)
        if self.newton:  # a quasi-Newton search that stalls goes on with Newton's steps
            self.phases[0].stall_feasible = (ipopt_options(
                settings, search=self.search is not None)["acceptable_constr_viol_tol"])
        self.nx = len(problem.chiT)
        self.cl, self.cu = self._constraint_bounds(limits, linear_lo)
        self.bounds = Bounds(self.lb, self.ub, self.cl, self.cu)
        self.scale: np.ndarray | None = None
        self.stopped = ""   # Ipopt's status before the exact continuation

    def _constraint_bounds(self, limits, linear_lo) -> tuple[np.ndarray, np.ndarray]:
        """cl <= g(z) <= cu: the final state, the sampled limits, the waypoints, the
        final-time bounds and the ramps' rate limits, in the rows' order.
        """
        sh, problem = self.sh, self.problem
        xT = np.asarray(problem.chiT, float)
        free = sh.system.nx - len(xT)   # lagged thrusts after the 12 components: free
        cl = np.concatenate([xT, np.full(free, -np.inf)])
        cu = np.concatenate([xT, np.full(free, np.inf)])
        if sh.path is not None:  # the sampled limits, arc by arc and sample by sample
            reps = sh.n_path // len(sh.path.components)
            cl = np.concatenate([cl, np.tile(limits[0][sh.path.components], reps)])
            cu = np.concatenate([cu, np.tile(limits[1][sh.path.components], reps)])
        wp_lo, wp_hi = self.obj.bounds()   # the waypoints at the legs' ends
        cl, cu = np.concatenate([cl, wp_lo]), np.concatenate([cu, wp_hi])
        n_clear = self.obj.n_clearance_rows   # g(p) <= 0 at the path samples
        cl, cu = np.concatenate([cl, np.full(n_clear, -np.inf)]), np.concatenate(
            [cu, np.zeros(n_clear)])
        if self.time_row:  # T_lo <= sum(xi) + p S <= T_hi
            T_lo, T_hi = problem.final_time_bounds
            cl, cu = np.append(cl, T_lo), np.append(cu, T_hi)
        if linear_lo is not None:  # r_j S >= |b_j - a_j| on every ramp
            cl = np.concatenate([cl, linear_lo])
            cu = np.concatenate([cu, np.full(len(linear_lo), np.inf)])
        return cl, cu

    # -- the phases ---------------------------------------------------------------

    def first(self) -> IpoptOutcome:
        """The first phase: the search (or the only solve) from the start."""
        # minimum time in scaled units; with an energy term in z's own units (the
        # thrusts in half ranges keep an energy objective's starts from converging)
        scale = variable_scale(self.start.durations, self.problem.tau_min,
                               self.problem.tau_max) if self.obj.b == 0 else None
        if scale is not None and self.sh.n_ramps:  # ramps in the durations' unit
            scale = np.concatenate([scale, np.full(self.sh.n_ramps, scale[0])])
        self.scale = scale
        return minimize(self.phases[0], self.z0, self.bounds,
                        ipopt_options(self.settings, search=self.search is not None,
                                      exact=self.exact), x_scale=scale)

    def go_on(self, q, last: IpoptOutcome, exact: bool,
              max_iter: int | None = None) -> IpoptOutcome:
        """Ipopt on phase q from the primal-dual point of ``last``."""
        opts = merge_options({} if max_iter is None else {"max_iter": max_iter},
                             warm_start=True,
                             defaults=ipopt_options(self.settings, exact=exact))
        return minimize(q, last.x, self.bounds, opts, Multipliers.of(last),
                        x_scale=self.scale)

    def exact_phase(self) -> _StppExactProblem:
        """A phase with the exact Hessian at rtol, counted with the others."""
        q = _StppExactProblem(self.sh, self.problem, self.time_row, self.linear)
        q.bound = self.bound
        self.phases.append(q)
        return q

    def polish(self, out: IpoptOutcome) -> tuple[IpoptOutcome, Continuation]:
        """The converged search polished at rtol from its point."""
        if not self.newton:
            return self.go_on(self.obj, out, self.exact), Continuation.NONE
        # by Newton's steps from the search's primal-dual point (docs/methods.md,
        # "Search and polish"): the KKT point next to the search's, whatever rtol; a
        # polish not converged in POLISH_MAX_ITER exact iterations is done again with
        # the limited-memory Hessian
        polish = self.exact_phase()
        more = self.go_on(polish, out, True, POLISH_MAX_ITER)
        if more.converged or polish.dominated:
            return more, Continuation.POLISHED_EXACT
        out = self.go_on(self.obj, out, self.exact)
        if out.status == "acceptable":
            # kept: Newton's steps were just tried from next to it (docs/methods.md,
            # "After a failed Newton polish")
            return out, Continuation.NEWTON_POLISH_FAILED
        return out, Continuation.NONE

    def continue_exact(self, out: IpoptOutcome,
                       how: Continuation) -> tuple[IpoptOutcome, Continuation]:
        """A quasi-Newton start at the cap, stopped by a failed step, or stopped at the
        acceptable level, goes on from its primal-dual point with the exact Hessian, at
        rtol (docs/methods.md, "Continuation, dominated starts and the Hessian"); an
        acceptable point is kept if Newton's steps do not converge from it.
        """
        capped, failed = self._capped(out), self._failed(out)
        self.stopped = out.ipopt_status
        if not ((capped or failed or out.status == "acceptable") and self.newton
                and how is Continuation.NONE and not any(q.dominated for q in self.phases)):
            return out, how
        cont = self.exact_phase()
        more = self.go_on(cont, out, True)
        how = (Continuation.CAP if capped else Continuation.FAILED if failed
               else Continuation.ACCEPTABLE)
        if capped or failed or more.converged or cont.dominated:
            return more, how
        return out, Continuation.ACCEPTABLE_NOT_CONVERGED

    @staticmethod
    def _capped(out: IpoptOutcome) -> bool:
        return out.ipopt_status == "Maximum_Iterations_Exceeded"

    def _failed(self, out: IpoptOutcome) -> bool:
        """Stopped by a failed step, or by the intermediate callback where it stalled."""
        return (out.ipopt_status in QUASI_NEWTON_FAILURES
                or (out.ipopt_status == "User_Requested_Stop" and bool(self.phases[0].stalled)))

    # -- the record ---------------------------------------------------------------

    def integrations(self) -> int:
        """Arc integrations of the phases (a continuation shares its polish's
        shooting).
        """
        return sum(sh.integrations for sh in {id(q.sh): q.sh for q in self.phases}.values())

    def reason(self, status: str, how: Continuation, out: IpoptOutcome) -> str:
        """Why the start ended as it did (empty for a plain ``optimal``)."""
        reason = next((q.dominated for q in self.phases if q.dominated), "")
        if status == "acceptable" and how is Continuation.NEWTON_POLISH_FAILED:
            reason = (f"Ipopt's acceptable level: tol not reached (the exact Hessian's "
                      f"polish did not converge in {POLISH_MAX_ITER} iterations)")
        elif status == "acceptable":
            reason = ("Ipopt's acceptable level: tol not reached"
                      if how is Continuation.NONE else
                      "Ipopt's acceptable level: tol not reached with the exact Hessian"
                      if how is Continuation.POLISHED_EXACT else
                      "Ipopt's acceptable level: tol not reached with the exact Hessian "
                      "either")
        if how is Continuation.CAP:
            reason = "; ".join(filter(None, [
                f"limited-memory Hessian at max_iter {self.settings.max_iter}, continued "
                f"exact", reason]))
        elif how is Continuation.FAILED:
            why = self.phases[0].stalled or f"stopped by {self.stopped}"
            reason = "; ".join(filter(None, [f"limited-memory Hessian {why}, continued "
                                             f"exact", reason]))
        elif how is Continuation.ACCEPTABLE and status == "optimal":
            reason = "limited-memory Hessian at Ipopt's acceptable level, continued exact"
        elif how is Continuation.ACCEPTABLE_NOT_CONVERGED:
            reason = ("Ipopt's acceptable level: tol not reached; continued exact, which "
                      "did not converge: the acceptable point kept")
        if not reason and status not in CONVERGED:   # a record always says why
            reason = f"Ipopt stopped: {out.ipopt_status}"
        return reason

    def record(self, out: IpoptOutcome, how: Continuation) -> StartRecord:
        """The start's record from Ipopt's last point."""
        z, sh = out.x, self.sh
        durations, thrusts = sh.split(z)
        dominated = any(q.dominated for q in self.phases)
        status = "dominated" if dominated else out.status
        return StartRecord(
            name=self.start.name, status=status, ipopt_status=out.ipopt_status,
            reason=self.reason(status, how, out),
            ramps=sh.ramps(z) if sh.n_ramps else None, final_time=sh.final_time(z),
            objective=self.obj.objective(z), durations=durations,
            thrusts=thrusts.reshape(sh.n_arcs, sh.system.nu),
            iterations=sum(q.iterations for q in self.phases),
            search_iterations=self.search.iterations if self.search is not None else 0,
            multipliers=out.mult_g[:self.nx],
            constraint_violation=violation(out.g, self.cl, self.cu),
            integrations=self.integrations(), continuation=how)

    def invalid(self) -> StartRecord:
        """The record of a start outside the model's valid domain."""
        return StartRecord(
            name=self.start.name, status="error", ipopt_status="Invalid_Starting_Point",
            reason="the start leaves the model's valid domain", final_time=float("nan"),
            objective=float("inf"), durations=self.start.durations,
            thrusts=self.start.thrusts, ramps=None, iterations=0, search_iterations=0,
            multipliers=np.full(len(self.problem.chi0), np.nan),
            constraint_violation=float("inf"), integrations=self.integrations())


def solve_start(task: StartTask, start: StppStart) -> StartRecord:
    """Solve STPP_p from one start, phase by phase (module docstring).

    Parameters
    ----------
    task : StartTask
        The arc system, the problem (its bounds, limits, waypoints, objective and
        final-time bounds), p, the settings, the junction ramp (s) and the objective
        above which the start is stopped as ``dominated``.
    start : StppStart

    Returns
    -------
    StartRecord
    """
    t0 = time.perf_counter()
    run = _Run(task, start)
    try:
        out = run.first()
        how = Continuation.NONE
        if run.search is not None and out.converged:
            out, how = run.polish(out)
        out, how = run.continue_exact(out, how)
        rec = run.record(out, how)
    except InvalidPoint:  # the start itself is outside the domain
        rec = run.invalid()
    rec.wall_time = time.perf_counter() - t0
    rec.initial_durations, rec.initial_thrusts = start.durations, start.thrusts
    return rec
