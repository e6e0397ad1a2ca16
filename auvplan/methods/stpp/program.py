"""The small NLP of one STPP_p (docs/methods.md, "STPP_p"):

    min  sum(xi) + p S   s.t.  x(t_f; z) = chi_T,  xi >= 0,  tau^i in U

as the problem object of :func:`auvplan.solvers.ipopt.minimize`, with exact first
derivatives from :mod:`.shooting` and a limited-memory or exact Hessian, and its
Ipopt options.
"""
from __future__ import annotations

import numpy as np

from auvplan.config.loader import StppSettings
from auvplan.methods.stpp.shooting import ArcSystem, InvalidPoint, Shooting, pitch_domain
from auvplan.model.problem import Problem
from auvplan.solvers.ipopt import EvaluationError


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
        self.waypoints = tuple(problem.waypoints)[:len(shooting.checkpoints)]
        n = shooting.n_arcs
        # d t_f / dz: 1 on the durations and on ramp durations that are unknowns
        self.grad = np.concatenate([np.ones(n), np.zeros(shooting.nz - n)])
        self.grad[shooting.nz - shooting.n_ramps:] = 1.0
        # A z >= c: the rate limits of the ramps (rows of :func:`_rate_rows`), or None
        self.linear = linear
        self.iterations = 0
        # J = a t_f + b E, E = sum_i xi_i P(tau^i) (docs/model.md section 4)
        self.a = float(problem.time_weight)
        self.b = float(problem.energy_weight)
        self.problem = problem
        self.time_row = time_row      # the final-time bounds as one more constraint row
        self._history: list = []      # Ipopt's (inf_pr, inf_du) per iteration
        # the seabed's and the keep-out zones' rows at the path samples (docs/model.md
        # section 2e), functions of the sampled x, y, z
        from auvplan.model.obstacles import PathConstraints

        self.clear = PathConstraints.of(problem)
        path = shooting.path
        if self.clear is not None and path is not None:
            comps = list(path.components)
            self._xyz = [comps.index(i) for i in range(3)]
            self._n_comps = len(comps)
        else:
            self.clear = None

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
    def n_clearance_rows(self) -> int:
        """Rows g(p) <= 0: one per sample and per seabed or zone."""
        if self.clear is None:
            return 0
        return self.sh.n_path // self._n_comps * self.clear.count

    def _clearance(self, value):
        """The rows' values (K c,), their Jacobian (K c, nz) and the sampled positions'
        Jacobian rows (K, 3, nz): K samples, c rows each.
        """
        assert self.clear is not None
        P = value.path.reshape(-1, self._n_comps)[:, self._xyz]            # (K, 3)
        JP = value.path_jacobian.reshape(-1, self._n_comps, self.sh.nz)[:, self._xyz]
        g, dg, _ = self.clear.evaluate(P)                                   # (K, c, 3)
        return g.ravel(), np.einsum("kca,kaz->kcz", dg, JP).reshape(-1, self.sh.nz), JP

    @property
    def n_waypoint_rows(self) -> int:
        return sum(len(w.equal) + int(len(w.near) > 0) for w in self.waypoints)

    def _waypoint_rows(self, value):
        """The waypoint rows' values and Jacobian (n_rows, nz): x_q[equal] and
        sum_i (x_q,i - w_i)^2 over the ``near`` components (docs/methods.md,
        "Waypoints").
        """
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
        clear = [self._clearance(value)[0]] if self.clear is not None else []
        return np.concatenate([value.final_state, value.path,
                               self._waypoint_rows(value)[0], *clear, *extra])

    def jacobian(self, z):
        value = self._eval(z)
        extra = [self.grad[None, :]] if self.time_row else []
        if self.linear is not None:
            extra.append(self.linear)
        clear = [self._clearance(value)[1]] if self.clear is not None else []
        return np.vstack([value.jacobian, value.path_jacobian,
                          self._waypoint_rows(value)[1], *clear, *extra]).ravel()

    def jacobianstructure(self):
        n_linear = 0 if self.linear is None else len(self.linear)
        rows, cols = np.indices((self.sh.system.nx + self.sh.n_path + self.n_waypoint_rows
                                 + self.n_clearance_rows + int(self.time_row) + n_linear,
                                 self.sh.nz))
        return rows.ravel(), cols.ravel()

    #: Set by :meth:`intermediate` when the start is stopped as dominated (the reason).
    dominated = ""
    #: Stop a start whose objective exceeds this (s; None: never), see DOMINATED_FACTOR.
    bound: float | None = None
    #: With a number here (the largest primal infeasibility of a feasible iterate), the
    #: phase is stopped where it stalls (:func:`search_stalled`); None: never.
    stall_feasible: float | None = None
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
#: (docs/methods.md, "STPP_p"): no plan that slow is wanted (STPP_1 of the suite stays
#: within twice T_NLP), and the starts that wander there spend most of a solve's time.
DOMINATED_FACTOR = 3.0


class _StppExactProblem(_StppProblem):
    """:class:`_StppProblem` with the exact Hessian of the Lagrangian
    (:meth:`.shooting.Shooting.lagrangian_hessian`; docs/methods.md, "Continuation,
    dominated starts and the Hessian"): minimum time (the objective is linear), constant arcs.
    """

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
        w_path = lam[nx:nx + sh.n_path].copy() if sh.n_path else None
        H_clear = None
        if self.clear is not None:   # mu . g(p_k): p_k's weights and its curvature
            assert w_path is not None
            mu = lam[k:k + self.n_clearance_rows].reshape(-1, self.clear.count)   # (K, c)
            P = value.path.reshape(-1, self._n_comps)[:, self._xyz]
            _, dg, d2g = self.clear.evaluate(P)
            W = w_path.reshape(-1, self._n_comps)
            W[:, self._xyz] += np.einsum("kc,kca->ka", mu, dg)
            w_path = W.ravel()
            JP = value.path_jacobian.reshape(-1, self._n_comps, sh.nz)[:, self._xyz]
            Hk = np.einsum("kc,kcab->kab", mu, d2g)                          # (K, 3, 3)
            H_clear = np.einsum("kaz,kab,kby->zy", JP, Hk, JP)
        try:
            H = sh.lagrangian_hessian(z, lam[:nx], w_path, w_inner or None,
                                      inner_hess or None)
        except InvalidPoint as exc:
            raise EvaluationError(str(exc)) from None
        if H_clear is not None:
            H = H + H_clear
        return H[self._rows, self._cols]


def exact_applies(problem, ramp: float) -> bool:
    """Whether the exact Hessian is implemented for the problem: minimum time, constant
    arcs (no ramps, no rate limits).
    """
    rated = bool(np.any(np.isfinite(problem.rate_limit)))
    return problem.energy_weight == 0.0 and ramp == 0.0 and not rated


def exact_hessian(settings: StppSettings, problem, ramp: float) -> bool:
    """Whether STPP solves with the exact Hessian: ``hessian: exact`` asked for, or a
    mission that keeps clear of a seabed or keep-out zones, where it applies
    (:func:`exact_applies`); the other cases keep the limited-memory approximation.
    Starts that cross a zone led the limited-memory search astray (the paper mission
    with a pile on its line: every start of STPP_2..4 beyond 3 T_NLP within ten
    iterations); with the exact Hessian they converge.
    """
    clear = problem.seabed is not None or bool(problem.keep_out)
    return (settings.hessian == "exact" or clear) and exact_applies(problem, ramp)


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
        # entries, and fewer starts reach the iteration cap
        opts["limited_memory_max_history"] = LBFGS_HISTORY
        # the low-rank Hessian as extra rows of one augmented system, factorised once,
        # instead of Sherman-Morrison's 2 x LBFGS_HISTORY back-solves per factorisation:
        # the same algorithm, cheaper iterations (docs/performance.md, "The quasi-Newton
        # Hessian as an extended system")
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
    tau^0, then between consecutive arcs, S = max_j |b_j - a_j| / r_j.
    """
    ends = np.vstack([initial[None], thrusts])
    step = np.abs(np.diff(ends, axis=0))
    return np.max(np.where(np.isfinite(rate), step / rate, 0.0), axis=1)


def _rate_rows(sh: Shooting, initial, rate) -> tuple:
    """The rate limits of the ramps as linear rows A z >= c (docs/methods.md,
    "Thruster rate limits"): r_j S_k -+ (b_j - a_j) >= 0 for each ramp k (from a to b)
    and rated control j; a is the initial thrust for the first ramp.
    """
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
