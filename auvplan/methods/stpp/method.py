"""STPP_p: the small NLP of the switching-time parameterisation, solved with Ipopt.

    min  sum(xi) + p S   s.t.  x(t_f; z) = chi_T,  xi >= 0,  tau^i in U

through :func:`auvplan.solvers.ipopt.minimize` with exact first derivatives from :mod:`.shooting` and a
limited-memory quasi-Newton Hessian. The problem is small and non-convex: it is
solved from several deterministic starts (:mod:`.warmstart`) and the best converged
solution is kept.
"""
from __future__ import annotations

import dataclasses
import functools
import time
from concurrent.futures import FIRST_COMPLETED, wait

import numpy as np

from auvplan.config.loader import Mission, StppSettings
from auvplan.model.problem import Problem
from auvplan.solvers.ipopt import EvaluationError, load, merge_options, minimize, violation
from auvplan.numerics.parallel import ForkedPool
from auvplan.methods.result import CONVERGED, Leg, StppResult, StppStartOutcome
from auvplan.numerics.flight import STATE_TOLERANCE, dense_violation, fly_legs
from auvplan.model.stability import junction_nodes
from auvplan.methods.stpp.shooting import ArcSystem, InvalidPoint, PathSamples, Shooting, pitch_domain
from auvplan.methods.stpp import warmstart as ws

def auv_system(problem: Problem) -> ArcSystem:
    """The vehicle's dynamics as an :class:`ArcSystem` (pitch kept off +-pi/2)."""
    return ArcSystem(problem.model.casadi_rhs(), rhs=problem.model.rhs_array,
                     domain=pitch_domain(), parameters=problem.model.parameters)


class _StppProblem:
    """The problem object (:func:`auvplan.solvers.ipopt.minimize`'s protocol) of one STPP_p."""

    def __init__(self, shooting: Shooting, problem=None, time_row: bool = False,
                 linear=None):
        self.sh = shooting
        # the waypoints at the checkpoints (legs' ends): their equal components, and
        # one row sum (x_i - w_i)^2 per waypoint passed within a distance
        self.waypoints = tuple(getattr(problem, "waypoints", ()))[:len(shooting.checkpoints)]
        n = shooting.n_arcs
        # d t_f / dz: 1 on the durations and on ramp durations that are unknowns
        self.grad = np.concatenate([np.ones(n), np.zeros(shooting.nz - n)])
        self.grad[shooting.nz - shooting.n_ramps:] = 1.0
        # A z >= c: the rate limits of the ramps (rows of :func:`_rate_rows`), or None
        self.linear = linear
        self.iterations = 0
        # J = a t_f + b E, E = sum_i xi_i P(tau^i) (docs/model.md section 4)
        self.a = float(getattr(problem, "time_weight", 1.0))
        self.b = float(getattr(problem, "energy_weight", 0.0))
        self.problem = problem
        self.time_row = time_row      # the final-time bounds as one more constraint row
        self._history = []            # Ipopt's (inf_pr, inf_du) per iteration

    def objective(self, z):
        J = self.a * self.sh.final_time(z)
        if self.b > 0:
            xi, taus = self.sh.split(z)
            J += self.b * self.problem.energy(xi, taus)
        return J

    def gradient(self, z):
        if self.b == 0 and self.a == 1.0:
            return self.grad
        g = self.a * self.grad
        if self.b > 0:
            from auvplan.model.problem import power_terms

            xi, taus = self.sh.split(z)
            p = self.problem
            n = self.sh.n_arcs
            g = g.copy()
            g[:n] += self.b * p.energy_rate(taus)
            dphi = power_terms(taus, p.tau_max - p.tau_min)[1]
            g[n:] += (self.b * xi[:, None] * p.power * dphi).ravel()
        return g

    def _eval(self, z):
        try:
            return self.sh.evaluate(z)
        except InvalidPoint as exc:
            raise EvaluationError(str(exc)) from None

    @property
    def n_waypoint_rows(self) -> int:
        return sum(len(w.equal) + int(len(w.near) > 0) for w in self.waypoints)

    def _waypoint_rows(self, value):
        """The waypoint rows' values and Jacobian (n_rows, nz): x_q[equal] and
        sum_i (x_q,i - w_i)^2 over the ``near`` components (docs/methods.md,
        "Waypoints")."""
        vals, jac = [], []
        for q, w in enumerate(self.waypoints):
            x, J = value.interior[q], value.interior_jacobian[q]
            vals.append(x[w.equal])
            jac.append(J[w.equal])
            if len(w.near):
                d = x[w.near] - w.state[w.near]
                vals.append([float(d @ d)])
                jac.append((2.0 * d)[None] @ J[w.near])
        if not vals:
            return np.zeros(0), np.zeros((0, self.sh.nz))
        return np.concatenate(vals), np.vstack(jac)

    def bounds(self):
        """(lower, upper) of the waypoint rows."""
        lo, hi = [], []
        for w in self.waypoints:
            lo.append(w.state[w.equal])
            hi.append(w.state[w.equal])
            if len(w.near):
                lo.append([-np.inf])
                hi.append([w.within ** 2])
        if not lo:
            return np.zeros(0), np.zeros(0)
        return np.concatenate(lo), np.concatenate(hi)

    def constraints(self, z):
        value = self._eval(z)
        extra = [[self.sh.final_time(z)]] if self.time_row else []
        if self.linear is not None:
            extra.append(self.linear @ z)
        return np.concatenate([value.final_state, value.path,
                               self._waypoint_rows(value)[0], *extra])

    def jacobian(self, z):
        value = self._eval(z)
        extra = [self.grad[None, :]] if self.time_row else []
        if self.linear is not None:
            extra.append(self.linear)
        return np.vstack([value.jacobian, value.path_jacobian,
                          self._waypoint_rows(value)[1], *extra]).ravel()

    def jacobianstructure(self):
        n_linear = 0 if self.linear is None else len(self.linear)
        rows, cols = np.indices((self.sh.system.nx + self.sh.n_path + self.n_waypoint_rows
                                 + int(self.time_row) + n_linear, self.sh.nz))
        return rows.ravel(), cols.ravel()

    #: Set by :meth:`intermediate` when the start is stopped as dominated (the reason).
    dominated = ""
    #: Stop a start whose objective exceeds this (s; None: never), see DOMINATED_FACTOR.
    bound = None
    #: With a number here (the largest primal infeasibility of a feasible iterate), the
    #: phase is stopped where it stalls (:func:`search_stalled`); None: never.
    stall_feasible = None
    #: Set by :meth:`intermediate` when the phase is stopped as stalled (the reason).
    stalled = ""

    def intermediate(self, alg_mod, iter_count, obj_value, inf_pr=0.0, inf_du=0.0,
                     *args):
        self.iterations = iter_count
        if self.bound is not None and obj_value > self.bound:
            self.dominated = (f"T {obj_value:.4g} s > {DOMINATED_FACTOR:g} T_NLP "
                              f"at iteration {iter_count}")
            return False
        if self.stall_feasible is not None:
            if iter_count == 0:
                self._history = []
            self._history.append((inf_pr, inf_du))
            if search_stalled(self._history, self.stall_feasible):
                self.stalled = (f"stalled at iteration {iter_count} (dual infeasibility "
                                f"{min(d for _, d in self._history[-STALL_WINDOW:]):.1e}, "
                                f"not halved in {STALL_WINDOW} feasible iterations)")
                return False
        return True


#: The iterations over which a stalled quasi-Newton search has not halved its dual
#: infeasibility (:func:`search_stalled`).
STALL_WINDOW = 10


def search_stalled(history, feasible: float) -> bool:
    """Whether a quasi-Newton search has stalled: its last :data:`STALL_WINDOW`
    iterates are feasible and the smallest of their dual infeasibilities is above half
    the smallest before them (docs/methods.md, "Continuation, dominated starts and the
    Hessian").

    Parameters
    ----------
    history : list of (float, float)
        Ipopt's (inf_pr, inf_du) of every iteration so far, the last the current one.
    feasible : float
        The largest inf_pr of a feasible iterate.

    Measured: a limited-memory search creeps along a curved valley of the 180-degree
    turn's STPP_5 (its T down by 4e-5 s per iteration, the dual infeasibility at 5e-3
    from iteration 12 to the cap) or circles an optimum it cannot resolve at the
    search's rtol (the moving start's STPP_6: T fixed to 1e-7, the dual infeasibility
    between 2e-6 and 8e-5 for 60 iterations, then 20 line-search trials per iteration);
    Newton's steps finish both from where they stalled.
    """
    if len(history) <= STALL_WINDOW:
        return False
    recent = history[-STALL_WINDOW:]
    if any(pr > feasible for pr, _ in recent):
        return False
    return min(d for _, d in recent) > 0.5 * min(d for _, d in history[:-STALL_WINDOW])


#: A start whose objective exceeds this multiple of the NLP's T is stopped as dominated
#: (docs/methods.md, "STPP_p"): no plan that slow is wanted, and the starts that wander
#: there spend most of a solve's time (measured over the suite: STPP_1 is at most 1.9
#: T_NLP; the wandering starts reach 4 to 12 T_NLP before they come back or hit the cap).
DOMINATED_FACTOR = 3.0


class _StppExactProblem(_StppProblem):
    """:class:`_StppProblem` with the exact Hessian of the Lagrangian
    (:meth:`.shooting.Shooting.lagrangian_hessian`; docs/methods.md, "Continuation,
    dominated starts and the Hessian"): minimum time (the objective is linear), constant arcs."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.sh.keep_dense = True
        self._rows, self._cols = np.tril_indices(self.sh.nz)

    def hessianstructure(self):
        return self._rows, self._cols

    def hessian(self, z, lam, obj_factor):
        sh = self.sh
        nx = sh.system.nx
        lam = np.asarray(lam, float)
        k = nx + sh.n_path
        w_inner, inner_hess = [], []
        value = self._eval(z)
        for q, w in enumerate(self.waypoints):    # the rows of _waypoint_rows, in order
            wq = np.zeros(nx)
            wq[w.equal] = lam[k:k + len(w.equal)]
            k += len(w.equal)
            Hq = None
            if len(w.near):   # y (sum (x_i - w_i)^2): gradient 2 y (x - w), curvature 2 y
                wq[w.near] += 2.0 * lam[k] * (value.interior[q][w.near] - w.state[w.near])
                Hq = np.zeros((nx, nx))
                Hq[w.near, w.near] = 2.0 * lam[k]
                k += 1
            w_inner.append(wq)
            inner_hess.append(Hq)
        try:
            H = sh.lagrangian_hessian(z, lam[:nx], lam[nx:nx + sh.n_path] if sh.n_path
                                      else None, w_inner or None, inner_hess or None)
        except InvalidPoint as exc:
            raise EvaluationError(str(exc)) from None
        return H[self._rows, self._cols]


def exact_applies(problem, ramp: float) -> bool:
    """Whether the exact Hessian is implemented for the problem: minimum time, constant
    arcs (no ramps, no rate limits)."""
    rated = bool(np.any(np.isfinite(getattr(problem, "rate_limit", np.inf))))
    return getattr(problem, "energy_weight", 0.0) == 0.0 and ramp == 0.0 and not rated


def exact_hessian(settings: StppSettings, problem, ramp: float) -> bool:
    """Whether STPP solves with the exact Hessian: ``hessian: exact`` asked for, where
    it applies (:func:`exact_applies`); the other cases keep the limited-memory
    approximation."""
    return settings.hessian == "exact" and exact_applies(problem, ramp)


#: Ipopt's unit of the arc durations, as a fraction of the start's final time.
#: Measured over the mission suite, p = 1..6, 4 starts (docs/methods.md, "STPP_p"):
#: 1/20 and 1/10 converge every case; 1 s leaves long missions' p = 6 without a
#: converged start, the mean arc duration and T/5 let short arcs collapse (the paper
#: mission's STPP_4..6 stop at STPP_3's T).
DURATION_UNIT = 1 / 20


def variable_scale(durations, lo, hi) -> np.ndarray:
    """Units of z in which Ipopt iterates on a minimum-time STPP
    (:func:`auvplan.solvers.ipopt.minimize`'s ``x_scale``): the durations in
    :data:`DURATION_UNIT` of the start's final time, each thrust in half its range
    (docs/methods.md, "STPP_p").

    Parameters
    ----------
    durations : ndarray, shape (p + 1,)
        The start's durations, s.
    lo, hi : ndarray, shape (nu,)
        Control bounds.

    Returns
    -------
    ndarray, shape ((p + 1) (1 + nu),)
    """
    durations = np.maximum(np.asarray(durations, float), 0.0)
    total = float(np.sum(durations))
    unit_time = DURATION_UNIT * total if total > 0 else 1.0
    half = np.where(hi > lo, (hi - lo) / 2, 1.0)
    return np.concatenate([np.full(len(durations), unit_time), np.tile(half, len(durations))])


def ipopt_options(settings: StppSettings, search: bool = False, exact: bool = False) -> dict:
    """Ipopt's options of one STPP start (of its search phase with ``search``).

    An acceptable point (Ipopt stops after ``acceptable_iter`` successive ones) must
    meet the terminal constraints as tightly as an optimal one (Ipopt's default allows
    a violation of 1e-2) and have complementarity within 1e-6: near degenerate optima
    (arcs of nearly zero duration, the case of p above what the mission needs) the
    quasi-Newton iterates reach that and then creep towards ``tol``. The search phase
    stops at ``settings.search_tol`` in both (its arcs are integrated to
    ``search_rtol``; docs/methods.md, "Search and polish").
    """
    if search:
        tol = viol = settings.search_tol
        acceptable_viol = 10 * viol
    else:
        tol, viol = settings.tol, max(settings.tol, 1e-10)
        acceptable_viol = viol
    opts = {"hessian_approximation": "exact" if exact else "limited-memory", "tol": tol,
            "constr_viol_tol": viol, "mu_strategy": "adaptive",
            "acceptable_iter": 3, "acceptable_constr_viol_tol": acceptable_viol,
            "acceptable_compl_inf_tol": 1e-6,
            "max_iter": settings.max_iter, "print_level": 0, "sb": "yes"}
    if not exact:
        # a longer quasi-Newton memory than Ipopt's 6 pairs: z has at most a few dozen
        # entries (measured over the suite: iterations -8 %, starts at the cap 17 -> 8)
        opts["limited_memory_max_history"] = LBFGS_HISTORY
        # the low-rank Hessian as extra rows of one augmented system, factorised once,
        # instead of Sherman-Morrison's 2 x LBFGS_HISTORY back-solves per factorisation:
        # Ipopt's own time 2.5 -> 1.1 ms per iteration, the same algorithm
        # (docs/performance.md, "The quasi-Newton Hessian as an extended system")
        opts["limited_memory_aug_solver"] = "extended"
    return opts


#: Pairs kept by the limited-memory Hessian of STPP (docs/methods.md, "STPP_p").
LBFGS_HISTORY = 20

#: How a quasi-Newton phase can fail where Newton's steps may go on (docs/methods.md,
#: "Continuation, dominated starts and the Hessian"): from the last iterate, as at the
#: iteration cap.
QUASI_NEWTON_FAILURES = ("Error_In_Step_Computation", "Restoration_Failed",
                         "Search_Direction_Becomes_Too_Small")

#: Ipopt's max_iter of the exact-Hessian polish (docs/methods.md, "Search and polish":
#: over the suite it converged in at most 10 iterations where it converged at all).
POLISH_MAX_ITER = 15


def _ramp_times(initial, thrusts, rate) -> np.ndarray:
    """The shortest ramps the rate limits allow, (p + 1,): from the initial thrust to
    tau^0, then between consecutive arcs, S = max_j |b_j - a_j| / r_j."""
    ends = np.vstack([initial[None], thrusts])
    step = np.abs(np.diff(ends, axis=0))
    return np.max(np.where(np.isfinite(rate), step / rate, 0.0), axis=1)


def _rate_rows(sh: Shooting, initial, rate) -> tuple:
    """The rate limits of the ramps as linear rows A z >= c (docs/methods.md,
    "Thruster rate limits"): r_j S_k -+ (b_j - a_j) >= 0 for each ramp k (from a to b)
    and rated control j; a is the initial thrust for the first ramp."""
    n, nu = sh.n_arcs, sh.system.nu
    first_S = sh.nz - sh.n_ramps
    rows, lower = [], []
    for k in range(sh.n_ramps):
        for j in np.flatnonzero(np.isfinite(rate)):
            for sign in (1.0, -1.0):
                row = np.zeros(sh.nz)
                row[first_S + k] = rate[j]
                row[n + k * nu + j] -= sign        # b = tau^k
                c = 0.0
                if k == 0:
                    c = -sign * initial[j]         # a = the initial thrust
                else:
                    row[n + (k - 1) * nu + j] += sign
                rows.append(row)
                lower.append(c)
    return np.array(rows), np.array(lower)


def solve_shooting(system: ArcSystem, x0, xT, lo, hi, switches: int, start,
                   settings: StppSettings, ramp: float = 0.0, limits=None, problem=None,
                   leg_arcs=None, bound=None):
    """Solve STPP_p from one start.

    Where ``settings.search_rtol`` is above ``settings.rtol`` the start is solved in
    two phases (docs/methods.md, "Search and polish"): Ipopt searches with every arc
    integrated to ``search_rtol`` and stops at ``search_tol``; from its primal-dual
    point (:data:`auvplan.solvers.ipopt.WARM_START_OPTIONS`) Ipopt polishes the plan with the
    arcs integrated to ``rtol``, to ``tol``: with the exact Hessian where it applies
    (:func:`exact_applies`; at most :data:`POLISH_MAX_ITER` iterations, else again
    with the limited-memory one, whose acceptable point is then kept). A
    limited-memory search at ``max_iter``, stalled (:func:`search_stalled`) or
    stopped by a failed step (:data:`QUASI_NEWTON_FAILURES`) goes on from its
    primal-dual point with the exact Hessian where it applies; any other search that
    does not converge is the start's outcome.

    Parameters
    ----------
    system : ArcSystem
    x0, xT : ndarray, shape (nx,)
    lo, hi : ndarray, shape (nu,)
        Control bounds.
    switches : int
    start : (durations, thrusts)
    settings : StppSettings
        Tolerances and iteration limit.
    ramp : float
    limits : tuple of ndarray (chi_min, chi_max), optional
        State limits, enforced at ``settings.path_samples`` points inside every
        constant arc (docs/methods.md, "State limits").
    problem : Problem, optional
        Its objective weights, power model and final-time bounds (default: minimum
        time, T free), and its waypoints.
    leg_arcs : sequence of int, optional
        Arcs per leg (summing to switches + 1) of a problem with waypoints: the state
        after each leg's last constant arc meets its waypoint (docs/methods.md,
        "Waypoints").
    bound : float, optional
        The start is stopped as ``dominated`` when its objective exceeds this (s).

    Returns
    -------
    dict
        ``status``, ``ipopt_status``, ``final_time``, ``durations``, ``thrusts``,
        ``iterations`` (of both phases), ``search_iterations`` (of the search phase,
        0 without one), ``constraint_violation``, ``integrations``.
    """
    path = _path_samples(limits, settings.path_samples)
    rate = np.asarray(getattr(problem, "rate_limit", np.full(system.nu, np.inf)), float)
    initial = (np.asarray(problem.initial_thrust, float) if np.any(np.isfinite(rate))
               else None)   # rate-limited thrusters: the ramps are unknowns
    checkpoints = (np.cumsum(leg_arcs)[:-1] - 1) if leg_arcs is not None else ()
    sh = Shooting(system, x0, switches, ramp, settings.rtol, settings.atol, path=path,
                  initial=initial, checkpoints=checkpoints)
    n = sh.n_arcs
    nu = system.nu
    thrusts0 = np.clip(start[1], lo, hi)
    ramps0 = (_ramp_times(initial, thrusts0, rate) if initial is not None else None)
    z0 = sh.join(np.maximum(start[0], 0.0), thrusts0, ramps0)
    lb = np.concatenate([np.zeros(n), np.tile(lo, n), np.zeros(sh.n_ramps)])
    ub = np.concatenate([np.full(n, np.inf), np.tile(hi, n), np.full(sh.n_ramps, np.inf)])
    T_lo, T_hi = getattr(problem, "final_time_bounds", (-np.inf, np.inf))
    time_row = bool(np.isfinite(T_lo) or np.isfinite(T_hi))
    linear, linear_lo = _rate_rows(sh, initial, rate) if initial is not None else (None, None)
    # hessian "exact" (docs/methods.md, "Continuation, dominated starts and the
    # Hessian"), where it applies
    exact = exact_hessian(settings, problem, ramp)
    kind = _StppExactProblem if exact else _StppProblem
    obj = kind(sh, problem, time_row, linear)
    # the search phase: the same problem with its arcs integrated to search_rtol (the
    # counters of a phase that did not run stay 0)
    search = None
    if settings.search_rtol > settings.rtol:
        search = kind(
            Shooting(system, x0, switches, ramp, settings.search_rtol,
                     settings.atol * settings.search_rtol / settings.rtol, path=path,
                     initial=initial, checkpoints=checkpoints), problem, time_row, linear)
    phases = [obj] if search is None else [search, obj]
    for q in phases:
        q.bound = bound
    newton = not exact and exact_applies(problem, ramp)
    if newton:  # a quasi-Newton search that stalls goes on with Newton's steps
        phases[0].stall_feasible = (ipopt_options(settings, search=search is not None)
                                    ["acceptable_constr_viol_tol"])
    xT = np.asarray(xT, float)
    nx = len(xT)
    free = system.nx - nx   # lagged thrusts after the 12 components: free at t_f
    cl = np.concatenate([xT, np.full(free, -np.inf)])
    cu = np.concatenate([xT, np.full(free, np.inf)])
    if sh.path is not None:  # the sampled limits, arc by arc and sample by sample
        reps = sh.n_path // len(sh.path.components)
        cl = np.concatenate([cl, np.tile(limits[0][sh.path.components], reps)])
        cu = np.concatenate([cu, np.tile(limits[1][sh.path.components], reps)])
    wp_lo, wp_hi = obj.bounds()   # the waypoints at the legs' ends
    cl, cu = np.concatenate([cl, wp_lo]), np.concatenate([cu, wp_hi])
    if time_row:  # T_lo <= sum(xi) + p S <= T_hi
        cl, cu = np.append(cl, T_lo), np.append(cu, T_hi)
    if linear is not None:  # r_j S >= |b_j - a_j| on every ramp
        cl = np.concatenate([cl, linear_lo])
        cu = np.concatenate([cu, np.full(len(linear_lo), np.inf)])
    continued = ""
    try:
        # minimum time in scaled units; with an energy term in z's own units
        # (measured: the paper mission at 1.3 T_min, fixed T, STPP_3 converges from 4
        # of 4 starts unscaled and from none with the thrusts in half ranges)
        scale = variable_scale(start[0], lo, hi) if obj.b == 0 else None
        if scale is not None and sh.n_ramps:  # ramps in the durations' unit
            scale = np.concatenate([scale, np.full(sh.n_ramps, scale[0])])
        out = minimize(phases[0], z0, lb, ub, cl, cu,
                       ipopt_options(settings, search=search is not None, exact=exact),
                       x_scale=scale)

        def go_on(q, last, exact_q, max_iter=None):
            """Ipopt on phase q from the primal-dual point of ``last``."""
            opts = merge_options({} if max_iter is None else {"max_iter": max_iter},
                                 warm_start=True,
                                 defaults=ipopt_options(settings, exact=exact_q))
            return minimize(q, last.x, lb, ub, cl, cu, opts, last.mult_g, last.mult_x_L,
                            last.mult_x_U, x_scale=scale)

        def exact_phase():
            """A phase with the exact Hessian at rtol, counted with the others."""
            q = _StppExactProblem(sh, problem, time_row, linear)
            q.bound = bound
            phases.append(q)
            return q

        if search is not None and out.converged:  # polished at rtol from its point
            if newton:
                # by Newton's steps from the search's primal-dual point (docs/methods.md,
                # "Search and polish"): the KKT point next to the search's, whatever
                # rtol; a polish not converged in POLISH_MAX_ITER exact iterations is
                # done again with the limited-memory Hessian
                polish = exact_phase()
                more = go_on(polish, out, True, POLISH_MAX_ITER)
                if more.converged or polish.dominated:
                    out, continued = more, "polished exact"
                else:
                    out = go_on(obj, out, exact)
                    if out.status == "acceptable":
                        # kept: Newton's steps were just tried from next to it
                        # (docs/methods.md, "After a failed Newton polish")
                        continued = "newton polish failed"
            else:
                out = go_on(obj, out, exact)
        capped = out.ipopt_status == "Maximum_Iterations_Exceeded"
        # stopped by a failed step, or by the intermediate callback where it stalled
        failed = (out.ipopt_status in QUASI_NEWTON_FAILURES
                  or (out.ipopt_status == "User_Requested_Stop" and bool(phases[0].stalled)))
        stopped = out.ipopt_status
        if ((capped or failed or out.status == "acceptable") and newton and not continued
                and not any(q.dominated for q in phases)):
            # a quasi-Newton start at the cap, stopped by a failed step, or stopped at
            # the acceptable level, goes on from its primal-dual point with the exact
            # Hessian, at rtol (docs/methods.md, "Continuation, dominated starts and
            # the Hessian"); an acceptable point is kept if Newton's steps do not
            # converge from it
            cont = exact_phase()
            more = go_on(cont, out, True)
            continued = "cap" if capped else "failed" if failed else "acceptable"
            if capped or failed or more.converged or cont.dominated:
                out = more
            else:
                continued = "acceptable, not converged"
    except InvalidPoint:  # the start itself is outside the domain
        return {"status": "error", "ipopt_status": "Invalid_Starting_Point",
                "reason": "the start leaves the model's valid domain",
                "final_time": float("nan"), "objective": float("inf"), "durations": start[0], "thrusts": start[1],
                "iterations": 0, "search_iterations": 0,
                "constraint_violation": float("inf"),
                "multipliers": np.full(len(x0), np.nan), "ramps": None,
                "integrations": _integrations(phases)}
    z = out.x
    durations, thrusts = sh.split(z)
    reason = next((q.dominated for q in phases if q.dominated), "")
    status = "dominated" if reason else out.status
    if status == "acceptable" and continued == "newton polish failed":
        reason = (f"Ipopt's acceptable level: tol not reached (the exact Hessian's polish "
                  f"did not converge in {POLISH_MAX_ITER} iterations)")
    elif status == "acceptable":
        reason = ("Ipopt's acceptable level: tol not reached" if not continued else
                  "Ipopt's acceptable level: tol not reached with the exact Hessian"
                  if continued == "polished exact" else
                  "Ipopt's acceptable level: tol not reached with the exact Hessian either")
    if continued == "cap":
        reason = "; ".join(filter(None, [f"limited-memory Hessian at max_iter "
                                         f"{settings.max_iter}, continued exact", reason]))
    elif continued == "failed":
        why = phases[0].stalled or f"stopped by {stopped}"
        reason = "; ".join(filter(None, [f"limited-memory Hessian {why}, continued exact",
                                         reason]))
    elif continued == "acceptable" and status == "optimal":
        reason = "limited-memory Hessian at Ipopt's acceptable level, continued exact"
    elif continued == "acceptable, not converged":
        reason = ("Ipopt's acceptable level: tol not reached; continued exact, which did "
                  "not converge: the acceptable point kept")
    if not reason and status not in CONVERGED:   # a record always says why
        reason = f"Ipopt stopped: {out.ipopt_status}"
    return {"status": status, "ipopt_status": out.ipopt_status, "reason": reason,
            "ramps": sh.ramps(z) if sh.n_ramps else None,
            "final_time": sh.final_time(z), "objective": obj.objective(z),
            "durations": durations, "thrusts": thrusts.reshape(n, nu),
            "iterations": sum(q.iterations for q in phases),
            "search_iterations": search.iterations if search is not None else 0,
            "multipliers": out.mult_g[:nx],
            "constraint_violation": violation(out.g, cl, cu),
            "integrations": _integrations(phases)}


def _integrations(phases) -> int:
    """Arc integrations of a start's phases (a continuation shares its polish's
    shooting)."""
    return sum(sh.integrations for sh in {id(q.sh): q.sh for q in phases}.values())


#: Re-solves with twice the path samples when the dense re-flight breaks a limit.
PATH_REFINEMENTS = 2
#: Points per arc of the dense re-flight that checks the limits.
CHECK_POINTS_PER_ARC = 400


def _dense_violation(sh, rec, problem) -> float:
    """The largest violation of the state limits on a dense re-flight of a start's
    plan (:func:`auvplan.numerics.flight.dense_violation`, :data:`CHECK_POINTS_PER_ARC` per
    segment; 0 without limits, inf if the re-flight fails)."""
    if not len(problem.state_limited):
        return 0.0
    segments = [(d, ua, ub) for _, d, ua, ub in
                sh.segments(sh.join(rec["durations"], rec["thrusts"], rec.get("ramps")))]
    return dense_violation(problem, segments, sh.x0, CHECK_POINTS_PER_ARC * len(segments),
                           sh.rtol, sh.atol)[0]


def _path_samples(limits, samples):
    """The :class:`~.shooting.PathSamples` of state limits (None without any)."""
    if limits is None:
        return None
    lo, hi = (np.asarray(a, float) for a in limits)
    comps = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
    return PathSamples(comps, int(samples)) if len(comps) else None


def leg_switches(problem, p) -> tuple:
    """p of every leg: an int for all legs, or one per leg (checked)."""
    legs = getattr(problem, "legs", 1)
    counts = (int(p),) * legs if np.ndim(p) == 0 else tuple(int(q) for q in p)
    if len(counts) != legs:
        from auvplan.config.errors import ConfigError

        raise ConfigError(f"give one switch count per leg ({legs}), not {len(counts)}",
                          key="stpp.leg_switches")
    return counts


def _arcs(problem, p) -> tuple:
    """Arcs per leg of STPP_p: p_l + 1 each."""
    return tuple(q + 1 for q in leg_switches(problem, p))


#: Variants of the NLP's structure (the bang-bang one) kept among the starts of a
#: continued STPP_p, before the splits of the plan of p - 1 (docs/methods.md, "The
#: splits of the previous plan").
CONTINUED_VARIANTS = 1


def split_name(rank: int) -> str:
    """The name of the continuation start that splits the arc of ``rank`` (0: the
    best-ranked, ``from-p-1``; then ``from-p-1:2``, ``from-p-1:3``, ...)."""
    return "from-p-1" if rank == 0 else f"from-p-1:{rank + 1}"


def _solve_start(task, start):
    system, problem, p, settings, ramp, bound = task
    name, durations, thrusts = start
    arcs = _arcs(problem, p)
    t0 = time.perf_counter()
    rec = solve_shooting(system, problem.chi0, problem.chiT, problem.tau_min,
                         problem.tau_max, sum(arcs) - 1, (durations, thrusts), settings,
                         ramp, limits=(problem.chi_min, problem.chi_max), problem=problem,
                         leg_arcs=arcs if len(arcs) > 1 else None, bound=bound)
    rec.update(name=name, wall_time=time.perf_counter() - t0,
               initial_durations=durations, initial_thrusts=thrusts)
    return rec


def _starts(nlp, problem, p, settings, previous, ramp, structure):
    """The starts of STPP_p, in order: (name, durations, thrusts). ``structure`` is the
    NLP control's segmentation into p + 1 pieces (:func:`.warmstart.segment`'s
    durations and thrusts), computed once per p of a series."""
    lo, hi = problem.tau_min, problem.tau_max
    durations, thrusts = structure
    out = [("nlp-structure", durations, thrusts)] + ws.variants(
        durations, thrusts, lo, hi, max(settings.starts - 1, 0), settings.seed)
    out = out[: max(settings.starts, 1)]
    one_less = tuple(q - 1 for q in leg_switches(problem, p))
    if (previous is not None and previous.converged and min(one_less) >= 0
            and leg_switches(problem, previous.switches) == one_less):
        # the continuation (docs/methods.md, "The splits of the previous plan"): the
        # NLP's structure and its bang-bang variant, then the plan of p - 1 with one
        # arc split, the starts - 1 best-ranked arcs, one start each, in place of the
        # perturbed variants (which fill in where that plan has fewer arcs)
        splits = [(split_name(rank), *start) for rank, start in enumerate(
            ws.split_arcs_legs(previous.durations, previous.thrusts, nlp.time,
                               nlp.control, lo, hi, tuple(q + 1 for q in one_less),
                               nlp_leg_ends(nlp), len(out) - 1))]
        head = 1 + CONTINUED_VARIANTS
        fill = max(len(out) - head - len(splits), 0)
        out = out[:head] + splits + out[head:head + fill]
    if ramp > 0.0:  # make room for the ramps: each junction takes S from its arcs
        fixed = []
        for name, dd, thr in out:
            dd = dd.copy()
            dd[:-1] -= ramp / 2
            dd[1:] -= ramp / 2
            fixed.append((name, np.maximum(dd, 0.0), thr))
        out = fixed
    return out


def _setup(mission: Mission, settings: StppSettings, nlp, say):
    """The problem of a mission and the NLP that seeds the starts (solved here when
    not given; see :func:`solve_stpp`)."""
    problem = Problem.from_mission(mission)
    rated = bool(np.any(np.isfinite(problem.rate_limit)))
    if rated and settings.ramp > 0:
        from auvplan.config.errors import ConfigError

        raise ConfigError("a vehicle with a rate_limit makes its own ramps (change over "
                          "rate); give ramp 0", file=mission.source or None,
                          key="stpp.ramp")
    if rated and not problem.is_time_optimal:
        from auvplan.config.errors import ConfigError

        raise ConfigError("the energy objective is not implemented with rate-limited "
                          "thrusters in STPP (the NLP takes it)",
                          file=mission.source or None, key="objective")
    if settings.ramp > 0 and not problem.is_time_optimal:
        from auvplan.config.errors import ConfigError

        raise ConfigError("the energy objective is not implemented with ramps (use "
                          "ramp 0)", file=mission.source or None, key="stpp.ramp")
    if nlp is None:   # Pyomo loads only here (1.2 s): not for a plan from an NLP file
        from auvplan.config.loader import with_overrides
        from auvplan.methods.nlp.method import solve_nlp

        if settings.warm_nodes is None:  # the first stable grid of the automatic NLP
            say("solving the NLP on its first stable grid for the switching structure")
            nlp = solve_nlp(mission, mission.nlp, first_level_only=True)
        else:
            say(f"solving the NLP on N = {settings.warm_nodes} for the switching structure")
            nlp = solve_nlp(mission, with_overrides(mission.nlp,
                                                    refine=(settings.warm_nodes,)))
        if not nlp.converged:
            say(f"warning: the warm-start NLP did not converge ({nlp.status})")
    return problem, nlp


def _infeasible(mission, problem, p, settings, reason) -> StppResult:
    """STPP_p of a mission that cannot be flown (the NLP's reason): no start tried."""
    n_u = len(problem.tau_min)
    return StppResult(
        status="infeasible", final_time=float("nan"), switches=p, durations=np.zeros(0),
        thrusts=np.zeros((0, n_u)), ramp=settings.ramp, terminal_error=float("nan"),
        time=np.zeros(1), state=np.asarray(problem.chi0, float)[None],
        control=np.zeros((1, n_u)), starts=[],
        initial_guess={"name": "", "durations": np.zeros(0), "thrusts": np.zeros((0, n_u))},
        diagnosis=reason, mission=mission, inputs=mission.inputs)


def solve_stpp(mission: Mission, settings: StppSettings | None = None, nlp=None,
               previous: StppResult | None = None, progress=None) -> StppResult:
    """Solve STPP_p for a mission.

    Parameters
    ----------
    mission : Mission
    settings : StppSettings, optional
        Defaults to ``mission.stpp``; ``settings.switches`` is p.
    nlp : NlpResult, optional
        An NLP solution of the same mission whose control seeds the starts. Without
        it, the NLP is solved here on a ``settings.warm_nodes`` grid with the NLP
        method's default initialisation.
    previous : StppResult, optional
        A solution with p - 1 switches: after the NLP's structure, the starts are
        that plan with one arc split (``from-p-1``, ``from-p-1:2``, ..., the arcs
        ranked by :func:`.warmstart.split_arcs`). Without it (and p > 1 the same
        for every leg), STPP_1 ... STPP_p-1 are solved first, each continued so by the
        next: the result is the one ``auvplan sweep`` gives for p.
    progress : callable, optional

    Returns
    -------
    StppResult
    """
    settings = settings or mission.stpp
    p = switches_of(settings)
    if np.ndim(p) == 0 and p > 1 and previous is None:
        # the continuation of a sweep: STPP_1 ... STPP_p, each p's starts with the plan
        # of p - 1 among them, so that STPP_p is the sweep's (docs/methods.md, "STPP_p")
        t0 = time.perf_counter()
        result = list(solve_series(mission, list(range(1, p + 1)), settings, nlp, None,
                                   progress))[-1]
        result.wall_time = time.perf_counter() - t0   # the whole continuation
        return result
    return list(solve_series(mission, [p], settings, nlp, previous, progress))[0]


class _Case:
    """One STPP_p of a series: its settings, the starts submitted so far and their
    records."""

    def __init__(self, p, settings):
        self.p, self.settings = p, settings
        self.submitted = {}     # start name -> (name, durations, thrusts)
        self.records = {}       # start name -> record
        self.order = None       # the start names in their final order, once known

    def complete(self) -> bool:
        return self.order is not None and all(n in self.records for n in self.order)


def _run_start(tasks, item):
    p, start = item
    return _solve_start(tasks[p], start)


def solve_series(mission: Mission, switches, settings: StppSettings | None = None,
                 nlp=None, previous: StppResult | None = None, progress=None,
                 known: dict | None = None):
    """Solve STPP_p for several p, as :func:`solve_stpp` would one after the other,
    with the starts of every p sharing the workers.

    The starts from the NLP's structure of every p (and its bang-bang variant) are
    queued from the beginning; the others (the ``from-p-1`` ones, see
    :func:`solve_stpp`, or the perturbed variants where STPP_{p-1} did not converge)
    when STPP_{p-1} is done, ahead of the starts of larger p. Each start is
    deterministic, so every result is the one :func:`solve_stpp` gives with
    ``previous`` the converged result for p - 1 (tested); the workers are just kept
    busy while the last starts of one p run.

    Parameters
    ----------
    mission : Mission
    switches : sequence of int
        The p, in the order the results are wanted (each p - 1 before p).
    settings : StppSettings, optional
        Defaults to ``mission.stpp``; ``switches`` replaces its ``switches``.
    nlp : NlpResult, optional
        As for :func:`solve_stpp`.
    previous : StppResult, optional
        A solution for the first p - 1.
    progress : callable, optional
    known : dict, optional
        p -> StppResult already available (e.g. read from a file): not solved, given
        back in its place, and the ``previous`` of p + 1 if it converged.

    Yields
    ------
    StppResult
        One per p, in order. ``wall_time`` is the time since the previous result (or
        the start): the times of a series add up to its wall time.
    """
    settings = settings or mission.stpp
    say = progress or (lambda msg: None)
    known = dict(known or {})
    t_last = time.perf_counter()
    switches = [int(p) if np.ndim(p) == 0 else tuple(int(q) for q in p) for p in switches]
    todo = [p for p in switches if p not in known]
    if not todo:
        for p in switches:
            yield known[p]
        return
    problem, nlp = _setup(mission, settings, nlp, say)
    if nlp.status == "infeasible" and nlp.diagnosis:  # no plan can fly it: say why
        for p in switches:
            yield known[p] if p in known else _infeasible(mission, problem, p, settings,
                                                          nlp.diagnosis)
        return
    system = auv_system(problem)
    ramp = settings.ramp
    cases = {p: _Case(p, case_settings(settings, p)) for p in todo}
    # the dominated bound on the objective a T (minimum time only: with an energy term
    # the objective is not a time)
    bound = (DOMINATED_FACTOR * problem.time_weight * nlp.final_time
             if nlp.converged and problem.is_time_optimal else None)
    tasks = {p: (system, problem, p, c.settings, ramp, bound) for p, c in cases.items()}
    queue = []   # (p, 0 for the continuation's starts else 1, list position, name)

    def push(case, starts):
        for rank, start in enumerate(starts):
            name = start[0]
            if name in case.submitted and _same_start(case.submitted[name], start):
                continue
            case.submitted[name] = start
            case.records.pop(name, None)
            # a p's splits of the previous plan first, best-ranked first; its other
            # starts farthest from a solution first (perturbed variants, the
            # bang-bang one, the NLP's structure: the long ones do not start last;
            # docs/performance.md, "The order of the starts")
            split = name.startswith("from-p-1")
            queue.append(((case.p, 0 if split else 1, rank if split else -rank, name),
                          case, start))
        queue.sort(key=lambda q: q[0])

    def release(case, prev):
        """The final start list of a case, once its previous result is known."""
        final = _starts(nlp, problem, case.p, case.settings, prev, ramp,
                        structures[case.p])
        case.order = [s[0] for s in final]
        push(case, final)

    # the NLP's switching structure in p + 1 pieces for every p, one dynamic programme
    structures = ws.segment_legs_for(nlp.time, nlp.control, problem.tau_min,
                                     problem.tau_max, {p: _arcs(problem, p) for p in todo},
                                     nlp_leg_ends(nlp))
    # the starts of every p that do not depend on p - 1: the NLP's structure and its
    # bang-bang variant (the rest of the list is the splits of the plan of p - 1 when
    # it converges, the perturbed variants otherwise), and every start of a p that no
    # plan of p - 1 can continue
    for c in cases.values():
        alone = _starts(nlp, problem, c.p, c.settings, None, ramp, structures[c.p])
        continued = min(leg_switches(problem, c.p)) >= 1
        push(c, alone[:1 + CONTINUED_VARIANTS] if continued else alone)
    n_starts = max(settings.starts, 1) * len(cases)
    prev = previous
    index = 0  # switches[index] is the next result to give
    load()  # before the workers fork: each inherits Ipopt instead of loading it
    with ForkedPool(functools.partial(_run_start, tasks), settings.jobs, n_starts) as pool:
        running = {}
        while index < len(switches):
            p = switches[index]
            if p in known:
                prev = known[p] if known[p].converged else None
                t_last = time.perf_counter()
                index += 1
                yield known[p]
                continue
            case = cases[p]
            if case.order is None:
                release(case, prev)
            if case.complete():
                records = [case.records[n] for n in case.order]
                result = _finish(mission, problem, nlp, system, case.settings, records,
                                 t_last, say)
                prev = result if result.converged else None
                t_last = time.perf_counter()
                index += 1
                yield result
                continue
            while queue and len(running) < pool.size:
                key, c, start = queue.pop(0)
                future = pool.submit((c.p, start))
                running[future] = (c, start)
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for future in done:
                c, start = running.pop(future)
                rec = future.result()
                if c.submitted.get(start[0]) is start:
                    c.records[start[0]] = rec
                    say(f"p = {c.p}, start {rec['name']}: {rec['status']}, T = "
                        f"{rec['final_time']:.6f} s, {rec['iterations']} iterations, "
                        f"{rec['wall_time']:.1f} s")


def case_settings(settings: StppSettings, p) -> StppSettings:
    """The settings of STPP_p: ``switches`` p, or ``leg_switches`` for per-leg counts."""
    if np.ndim(p) == 0:
        return settings.model_copy(update={"switches": int(p), "leg_switches": None})
    return settings.model_copy(update={"leg_switches": tuple(int(q) for q in p)})


def switches_of(settings: StppSettings):
    """The p a settings section asks for: ``leg_switches`` (a tuple) where given, else
    ``switches``."""
    return tuple(settings.leg_switches) if settings.leg_switches else settings.switches


def nlp_leg_ends(nlp) -> np.ndarray:
    """The grid index of every leg's ends of an NLP result (0 and N for one leg)."""
    legs = getattr(nlp, "legs", None) or ()
    if len(legs) < 2:
        return np.array([0, len(nlp.control)])
    return junction_nodes([leg.nodes for leg in legs])


def _same_start(a, b) -> bool:
    return a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])


def _legs(problem, sh: Shooting, z, arcs, terminal_error) -> list:
    """The :class:`~auvplan.methods.result.Leg` records of a plan: each leg ends after its last
    constant arc (a junction ramp after it belongs to the next leg); the waypoint
    misses from one re-flight (:func:`auvplan.numerics.flight.fly_legs`)."""
    segments = sh.segments(z)           # (start, duration, tau_a, tau_b)
    per_arc = 2 if (sh.initial is not None or sh.ramp > 0.0) else 1
    first = 1 if sh.initial is not None else 0      # the ramp from the initial thrust
    last_arcs = np.cumsum(arcs) - 1
    ends = [min(first + per_arc * int(a) + 1, len(segments)) for a in last_arcs]
    ends[-1] = len(segments)
    bounds = np.concatenate([[0.0], np.cumsum([seg[1] for seg in segments])])
    misses = np.full(len(arcs), np.nan)
    misses[-1] = terminal_error
    if len(arcs) > 1 and np.isfinite(terminal_error):
        states = fly_legs(problem.model, [seg[1:] for seg in segments], sh.x0, ends,
                          sh.rtol, sh.atol)
        misses[:-1] = problem.waypoint_miss(states[:-1])
    t = bounds[np.concatenate([[0], ends])]
    return [Leg(start=float(t[l]), duration=float(t[l + 1] - t[l]), miss=float(misses[l]),
                switches=int(arcs[l] - 1)) for l in range(len(arcs))]


#: Starts whose objectives agree to this (relative) reached the same optimum: among
#: them the best converged wins (:func:`best_converged`).
TIE = 1e-9


def best_converged(records: list) -> dict:
    """The winner among converged start records (docs/methods.md, "STPP_p").

    The smallest objective; of the starts within :data:`TIE` of it (the same optimum,
    reached to the last digits Ipopt resolves), one that ended ``optimal`` before one
    at the acceptable level, then the smallest constraint violation. Measured on the
    paper mission with a 0.5 s thruster lag, STPP_2: three starts at T = 13.7149708460 s
    within 2e-12 of each other, the smallest T acceptable with a violation of 4.1e-10
    (re-flown: 1.8e-9 m off the target), the tightest 9.2e-11.

    Parameters
    ----------
    records : list of dict
        The starts' records of :func:`solve_shooting` (``objective``, s for minimum
        time; ``status``; ``constraint_violation``, in the constraints' units), at
        least one.

    Returns
    -------
    dict
        The winning record.
    """
    lowest = min(r["objective"] for r in records)
    tied = [r for r in records if r["objective"] <= lowest + TIE * max(abs(lowest), 1.0)]
    return min(tied, key=lambda r: (r["status"] != "optimal", r["constraint_violation"]))


def _finish(mission, problem, nlp, system, settings, records, t_start, say) -> StppResult:
    """STPP_p's result from its starts' records: the best, its limits checked on a
    dense re-flight (solved again with more path samples where they are broken), the
    plan re-flown."""
    p, ramp = switches_of(settings), settings.ramp
    arcs = _arcs(problem, p)
    converged = [r for r in records if r["status"] in CONVERGED]
    if converged:
        best = best_converged(converged)
    else:
        best = min(records, key=lambda r: r["constraint_violation"])
    rated = np.any(np.isfinite(problem.rate_limit))
    sh = Shooting(system, problem.chi0, sum(arcs) - 1, ramp, settings.rtol, settings.atol,
                  initial=problem.initial_thrust if rated else None)
    # state limits hold at the path samples; where the dense re-flight breaks them
    # between samples, the best plan is solved again with twice the samples
    samples = settings.path_samples
    broken = _dense_violation(sh, best, problem)
    for _ in range(PATH_REFINEMENTS):
        if best["status"] not in CONVERGED or broken <= STATE_TOLERANCE["stpp"]:
            break
        samples *= 2
        say(f"p = {p}: the limits are broken by {broken:.1e} between the path samples; "
            f"again with {samples} samples per arc")
        again = settings.model_copy(update={"path_samples": samples})
        rec = _solve_start((system, problem, p, again, ramp, None),
                           (f"{best['name']}+samples{samples}", best["durations"],
                            best["thrusts"]))
        records.append(rec)
        if rec["status"] not in CONVERGED:
            break
        best = rec
        broken = _dense_violation(sh, best, problem)
    z = sh.join(best["durations"], best["thrusts"], best.get("ramps"))
    try:
        tt, xx, uu = sh.simulate(z)
        err = float(np.max(np.abs(xx[-1][:len(problem.chiT)] - problem.chiT)))
    except InvalidPoint:
        tt, xx, uu = np.zeros(1), problem.chi0[None], np.zeros((1, len(problem.tau_min)))
        err = float("inf")
    if not np.isfinite(err):
        broken = 0.0  # the terminal error reports the failed re-flight
    legs = _legs(problem, sh, z, arcs, err)
    status = best["status"] if best["status"] != "dominated" else "not_converged"
    if status in CONVERGED and broken > STATE_TOLERANCE["stpp"]:
        status = "not_converged"   # never passed off as a plan that obeys the limits
    starts = [StppStartOutcome(**{f.name: r[f.name] for f in dataclasses.fields(
        StppStartOutcome)}) for r in records]
    energy = (problem.energy(best["durations"], best["thrusts"])
              if ramp == 0 and best.get("ramps") is None else float("nan"))
    return StppResult(
        status=status, final_time=best["final_time"], switches=p, state_violation=broken,
        energy=energy,
        durations=np.asarray(best["durations"]), thrusts=np.asarray(best["thrusts"]),
        ramp=ramp, ramps=best.get("ramps"), terminal_error=err, time=tt, state=xx,
        control=uu, starts=starts, legs=legs,
        initial_guess={"name": best["name"], "durations": best["initial_durations"],
                       "thrusts": best["initial_thrusts"]},
        iterations=best["iterations"], terminal_multipliers=best["multipliers"],
        nlp_final_time=nlp.final_time if nlp.converged else float("nan"),
        mission=mission,
        wall_time=time.perf_counter() - t_start, inputs=mission.inputs,
        options={**{k: v for k, v in ipopt_options(
            settings, exact=exact_hessian(settings, problem, ramp)).items()
                    if k not in ("print_level", "sb")},
                 "rtol": settings.rtol, "atol": settings.atol,
                 "search_rtol": settings.search_rtol, "search_tol": settings.search_tol,
                 "starts": settings.starts,
                 "seed": settings.seed})
