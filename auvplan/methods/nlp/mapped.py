"""A backend that compiles one Heun step of the Pyomo model and maps it over the grid.

The NLP of :func:`~auvplan.methods.nlp.transcription.build_model` is N copies of one block: the
12 defects of interval k involve only ``chi[k, :]``, ``tau[k, :]``, ``chi[k+1, :]`` and
``T``. Writing and importing all N copies as an NL file and expanding them to CasADi SX
grows into minutes at N = 4000 (docs/performance.md); this backend instead

1. builds the problem's Pyomo model on *two* intervals (the step does not depend on N:
   h = T * (1/N) with 1/N a parameter) and reads the defect expressions of one
   interval from it into a CasADi SX function ``step(chi_k, tau_k, chi_k1, T, 1/N)``
   (a walk over the Pyomo expression tree: the model stays the source of truth, and
   the physics is not re-derived);
2. checks that the other interval's defects are the same function (a repeated block);
3. differentiates that one step (Jacobian and lower-triangle Hessian blocks) and
   compiles them to C with a loop over the grid (:func:`auvplan.numerics.kernels.grid_function`);
4. takes the bounds of the unknowns from the two-interval model's variables (first,
   interior and last node; T; thrust), and the objective's smoothing term (a sum over
   the intervals' thrust, docs/model.md section 5) from
   :class:`~auvplan.methods.nlp.transcription.Effort`; it keeps the point and the
   multipliers in arrays (:meth:`_MapCompiled.initialise`, :meth:`_MapCompiled.extract`);
   :func:`pyomo_order` maps them onto a full model's variables for anyone who builds
   one.

A test compares its objective, gradient, constraints, Jacobian and Hessian of the
Lagrangian with the NL path at a random point.
"""
from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
import pyomo.core as pe
from pyomo.core.expr.numvalue import native_numeric_types

from auvplan.config.errors import SolverError
from auvplan.methods.nlp import transcription as tr
from auvplan.methods.nlp.interface import Backend, Compiled
from auvplan.solvers.ipopt import (
    Bounds,
    Multipliers,
    SolveReport,
    merge_options,
    minimize,
    violation,
)

_FUNCTIONS = {"sin", "cos", "tan", "exp", "log", "sqrt", "asin", "acos", "atan",
              "sinh", "cosh", "tanh"}


def pyomo_to_casadi(expr, symbols: dict, cache: dict | None = None):
    """Convert a Pyomo expression to CasADi, substituting variables.

    Parameters
    ----------
    expr : Pyomo expression, variable, named expression or number
    symbols : dict
        ``id(VarData) -> casadi.SX``; fixed variables not in it become their values.
    cache : dict, optional
        Converted named expressions, shared between calls (``id -> SX``).

    Returns
    -------
    casadi.SX or float
    """
    import casadi as ca

    cache = {} if cache is None else cache

    def conv(e):
        if e.__class__ in native_numeric_types:
            return float(e)
        if id(e) in symbols:  # a variable or parameter of the block
            return symbols[id(e)]
        if e.is_variable_type():
            key = id(e)
            if key in symbols:
                return symbols[key]
            if e.fixed:
                return float(e.value)
            raise SolverError(f"variable {e.name} is outside the block")
        if e.is_named_expression_type():
            key = id(e)
            if key not in cache:
                cache[key] = conv(e.expr)
            return cache[key]
        if not e.is_expression_type():  # a parameter or a numeric constant
            return float(pe.value(e))
        key = id(e)
        if key in cache:
            return cache[key]
        cache[key] = out = _node(e, [conv(a) for a in e.args])
        return out

    def _node(e, args):
        name = type(e).__name__
        if name in ("SumExpression", "LinearExpression", "NPV_SumExpression",
                    "_MutableSumExpression", "_MutableLinearExpression"):
            out = args[0]
            for a in args[1:]:
                out = out + a
            return out
        if name in ("ProductExpression", "MonomialTermExpression", "NPV_ProductExpression"):
            return args[0] * args[1]
        if name in ("DivisionExpression", "NPV_DivisionExpression"):
            return args[0] / args[1]
        if name in ("NegationExpression", "NPV_NegationExpression"):
            return -args[0]
        if name in ("PowExpression", "NPV_PowExpression"):
            return args[0] ** args[1]
        if name in ("AbsExpression", "NPV_AbsExpression"):
            return ca.fabs(args[0])
        if name in ("UnaryFunctionExpression", "NPV_UnaryFunctionExpression"):
            fn = e.getname()
            if fn in _FUNCTIONS:
                return getattr(ca, fn)(args[0])
        raise SolverError(f"cannot convert Pyomo expression node {name}")

    return conv(expr)


def _step_function(model, k):
    """CasADi ``step(chi_k, tau_k, chi_k1, T, 1/N, theta) -> defect_k`` read from the
    model, theta its vehicle's numbers (the parameters ``model.theta``).
    """
    import casadi as ca

    nx, nu = model.nx, model.nu
    chi_k = ca.SX.sym("chi_k", nx)
    tau_k = ca.SX.sym("tau_k", nu)
    chi_k1 = ca.SX.sym("chi_k1", nx)
    T = ca.SX.sym("T")
    inv_N = ca.SX.sym("inv_N")
    theta = ca.SX.sym("theta", len(model.Theta))
    symbols = {id(model.T[0]): T, id(model.inv_N[0]): inv_N}  # interval k is in leg 0
    for i in model.Theta:
        symbols[id(model.theta[i])] = theta[i]
    for i in range(nx):
        symbols[id(model.chi[k, i])] = chi_k[i]
        symbols[id(model.chi[k + 1, i])] = chi_k1[i]
    for j in range(nu):
        symbols[id(model.tau[k, j])] = tau_k[j]
    cache: dict = {}
    rows = []
    for i in range(nx):
        c = model.defect[k, i]
        rows.append(pyomo_to_casadi(c.body, symbols, cache) - pe.value(c.upper))
    return ca.Function("step", [chi_k, tau_k, chi_k1, T, inv_N, theta],
                       [ca.vertcat(*rows)])


def _local_rank(nx: int, nu: int) -> np.ndarray:
    """Rank of each local unknown z = (chi_k, tau_k, chi_k1, T_l) in the global ordering
    (T_0..T_L-1, chi_0..chi_N, tau_0..tau_N-1) of :class:`_MapCompiled`: the same for
    every k (the durations come first).
    """
    return np.array(list(range(nx)) + [10 * nx + j for j in range(nu)]
                    + [nx + i for i in range(nx)] + [-1])


def _step_derivatives(step, nx: int, nu: int):
    """Sparse Jacobian and Lagrangian-Hessian kernels of one step.

    Returns
    -------
    dict
        ``g(z, theta) -> (n_x,)``, ``jac(z, theta) -> nnz values`` and
        ``hess(z, lam, theta) -> values`` of the lower triangle (in the global
        ordering, :func:`_local_rank`) of the Hessian of ``lam . g``, and their local
        (row, col) patterns, with z = (chi_k, tau_k, chi_k1, T, 1/N) of length
        2 n_x + 2 + n_u (n_x = 12, or 12 + n_u with lagged thrusters), differentiated
        in all but the last entry (1/N is a parameter: one kernel serves every grid),
        and theta the vehicle's numbers (one kernel serves every vehicle of a
        structure).
    """
    import casadi as ca

    nz = 2 * nx + 2 + nu
    z = ca.SX.sym("z", nz)
    lam = ca.SX.sym("lam", nx)
    theta = ca.SX.sym("theta", step.size1_in(5))
    g = step(z[0:nx], z[nx:nx + nu], z[nx + nu:2 * nx + nu], z[2 * nx + nu],
             z[2 * nx + nu + 1], theta)
    J = ca.jacobian(g, z[:nz - 1])
    H = ca.hessian(ca.dot(lam, g), z[:nz - 1])[0]
    Jsp, Hsp = J.sparsity(), H.sparsity()
    Jr, Jc = Jsp.get_triplet()
    Hr, Hc = (np.array(a) for a in Hsp.get_triplet())
    rank = _local_rank(nx, nu)
    keep = np.flatnonzero(rank[Hr] >= rank[Hc])  # Ipopt takes one triangle
    return {
        "g": ca.Function("g_step", [z, theta], [g]),
        "jac": ca.Function("jac_step", [z, theta], [J.nz[:]]),
        "hess": ca.Function("hess_step", [z, lam, theta], [H.nz[keep.tolist()]]),
        "jac_pattern": (np.array(Jr), np.array(Jc)),
        "hess_pattern": (Hr[keep], Hc[keep]),
    }


#: The step models: a two-interval Pyomo model of the problem (interval 1 is the step,
#: interval 0 the check that it is a repeated block), its bounds and its kernels bound
#: to the vehicle's numbers, per problem object (the same for every grid: 1/N is a
#: parameter of the step).
_STEPS: dict = {}
#: The step's kernels per model structure (:attr:`auvplan.model.vehicle.VehicleModel.structure`):
#: the vehicle's numbers are an input of the step, so every problem of one structure
#: (another vehicle of the same zero pattern, another current, the cold starts' copy
#: with T floored) reads, differentiates and compiles the step once.
_KERNELS: dict = {}


class _Step(NamedTuple):
    """What the mapped backend reads from the two-interval Pyomo model."""

    kernels: dict
    grids: dict                 # the kernels' grid loops, "g", "jac", "hess", theta bound
    T_bounds: tuple
    tau_bounds: np.ndarray      # (n_u, 2)
    chi0_bounds: np.ndarray     # (n_x, 2), the first node's
    chi_bounds: np.ndarray      # (n_x, 2), an interior node's
    chiN_bounds: np.ndarray     # (n_x, 2), the last node's
    junction_bounds: np.ndarray  # (legs - 1, n_x, 2), the waypoints' nodes'
    near: tuple                 # per waypoint with ``within``: (q, components, centre, r)


def _bounds(var) -> tuple:
    return (-np.inf if var.lb is None else float(var.lb),
            np.inf if var.ub is None else float(var.ub))


def _kernels(model) -> dict:
    """The step read from a two-interval model, checked to be a repeated block, and
    its derivative kernels (:func:`_step_derivatives`).
    """
    nx, nu = model.nx, model.nu
    step = _step_function(model, 1)
    # the repeated block: interval 0, read from the model with its own variables, must
    # be the same function (checked at random arguments)
    probe = _step_function(model, 0)
    rng = np.random.default_rng(0)
    args = [rng.normal(size=nx), rng.normal(size=nu), rng.normal(size=nx), 7.3, 0.01,
            rng.normal(size=len(model.Theta))]
    if not np.allclose(np.array(probe(*args)), np.array(step(*args)), rtol=1e-14,
                       atol=1e-14):
        raise SolverError("interval 0 of the model is not the same block as interval 1")
    return _step_derivatives(step, nx, nu)


def step_model(problem) -> _Step:
    """Build the problem's Pyomo model on two intervals (cached per problem) and read
    the variables' bounds from it (with waypoints: one interval more per leg, whose
    end nodes give the waypoints' bounds), and the step and its derivative kernels
    (once per model structure, :data:`_KERNELS`), their grid loops bound to the
    problem's vehicle numbers.
    """
    from auvplan.numerics.kernels import grid_function

    key = id(problem)
    cached = _STEPS.get(key)
    if cached is not None and cached[0] is problem:
        return cached[1]
    legs = problem.legs
    structure = problem.model.structure
    # the step is read from the model once per structure; after that the model gives
    # the bounds alone, built without its defects (their expressions are the larger
    # part of the build with a gridded current)
    model = tr.build_model(problem, (2,) + (1,) * (legs - 1),
                           dynamics=structure not in _KERNELS)
    ends = tr.junction_nodes(model.nodes)
    nx, nu = model.nx, model.nu
    # a model of the problem protocol without a structure: its own kernels, numbers in
    if structure not in _KERNELS:
        _KERNELS[structure] = _kernels(model)
    kernels = _KERNELS[structure]
    theta = problem.model.parameters
    grids = {name: grid_function(kernels[name], parameters=theta)
             for name in ("g", "jac", "hess")}
    # the within rows sum_i (chi_i - w_i)^2 <= r^2, read from the model's constraints
    near = []
    if hasattr(model, "near"):
        for q in model.near:
            w = problem.waypoints[q]
            near.append((q, w.near.copy(), w.state[w.near].copy(),
                         float(pe.value(model.near[q].upper))))
    out = _Step(kernels=kernels, grids=grids, T_bounds=_bounds(model.T[0]),
                tau_bounds=np.array([_bounds(model.tau[0, j]) for j in range(nu)]),
                chi0_bounds=np.array([_bounds(model.chi[0, i]) for i in range(nx)]),
                chi_bounds=np.array([_bounds(model.chi[1, i]) for i in range(nx)]),
                chiN_bounds=np.array([_bounds(model.chi[model.N, i]) for i in range(nx)]),
                junction_bounds=np.array([[_bounds(model.chi[int(k), i]) for i in range(nx)]
                                          for k in ends[1:-1]]).reshape(legs - 1, nx, 2),
                near=tuple(near))
    while len(_STEPS) >= 4:  # a few problems at a time are enough (one solve's levels,
        del _STEPS[next(iter(_STEPS))]   # its cold starts' floored copy, a leg)
    _STEPS[key] = (problem, out)
    return out


def pyomo_order(model) -> tuple:
    """The Pyomo variables and constraints of a full model in the order of the mapped
    backend's unknowns (T_0..T_L-1, chi_0..chi_N, tau_0..tau_N-1, row by row) and rows
    (defect k, component i; the rate rows, up and down per interval and control; the
    legs' total time; the waypoints' within rows; the clearance rows, node by node),
    for loading its point into the model.
    """
    N, nx = model.N, model.nx
    variables = [model.T[l] for l in range(len(model.nodes))] \
        + [model.chi[k, i] for k in range(N + 1) for i in range(nx)] \
        + [model.tau[k, j] for k in range(N) for j in range(model.nu)]
    rows = [model.defect[k, i] for k in range(N) for i in range(nx)]
    if hasattr(model, "rate_up"):
        rated = sorted({j for _, j in model.rate_up})
        rows += [c[k, j] for k in range(N) for j in rated
                 for c in (model.rate_up, model.rate_down)]
    if hasattr(model, "total_time"):
        rows.append(model.total_time)
    if hasattr(model, "near"):
        rows += [model.near[q] for q in model.near]
    if hasattr(model, "clearance"):
        rows += [model.clearance[k, c] for k in range(1, N) for c in model.ClearRows]
    return variables, rows


class MapBackend(Backend):
    """One Heun step read from the Pyomo model; its derivatives mapped over the grid.

    The full N-interval Pyomo model is never built: the step, its kernels and the
    bounds come from the two-interval model of :func:`step_model`, built once per
    problem (the full model's build and the solution's load grow with N). Ipopt
    (:func:`auvplan.solvers.ipopt.minimize`) gets the
    constraints, the sparse Jacobian and the sparse Hessian of the Lagrangian as
    triplets assembled from N evaluations of the compiled step.
    """

    name = "casadi-map"

    def compile(self, problem, N, options, smoothing=0.0):
        """See :meth:`auvplan.methods.nlp.interface.Backend.compile`."""
        nodes = tr.leg_nodes(problem, N)
        t0 = time.perf_counter()
        step = step_model(problem)
        times = {"build": time.perf_counter() - t0}
        t0 = time.perf_counter()
        compiled = _MapCompiled(problem, nodes, step, options, smoothing)
        times["setup"] = time.perf_counter() - t0
        compiled.setup_times = times
        return compiled


class _MapCompiled(Compiled):
    """Triplet assembly of the grid's NLP from step kernels evaluated over the grid
    (:func:`~auvplan.numerics.kernels.grid_function`: one compiled C loop per evaluation, into
    preallocated arrays), for :func:`auvplan.solvers.ipopt.minimize`. The point and the
    multipliers live in arrays (:meth:`initialise`, :meth:`extract`).

    Unknowns x = (T_0..T_L-1, chi_0..chi_N, tau_0..tau_N-1); rows: the defects, the
    rate limits (linear), the waypoints' ``within`` rows (quadratic).
    """

    def __init__(self, problem, nodes, step: _Step, options, smoothing=0.0):
        kernels = step.kernels
        N = sum(nodes)
        L = len(nodes)
        self.options, self.N, self.nodes, self.L = options, N, tuple(nodes), L
        nu, nx = len(step.tau_bounds), len(step.chi0_bounds)
        self.nu, self.nx = nu, nx
        n_chi = nx * (N + 1)
        k = np.arange(N)
        leg = tr.leg_of_interval(nodes)
        self._leg = leg
        self._inv_N = 1.0 / np.asarray(nodes, float)
        n = L + n_chi + nu * N
        self.n, self.m = n, nx * N
        self._chi = slice(L, L + n_chi)
        self._tau = slice(L + n_chi, n)
        # global index of each local entry z = (chi_k, tau_k, chi_k1, T_l, 1/N_l):
        # (N, 2 n_x + 2 + n_u); 1/N_l is read from past the unknowns
        self.idx = np.vstack([L + nx * k + i for i in range(nx)]
                             + [L + n_chi + nu * k + j for j in range(nu)]
                             + [L + nx * (k + 1) + i for i in range(nx)]
                             + [leg, n + leg]).T.copy()
        self._xbuf = np.empty(n + L)
        self._xbuf[n:] = self._inv_N
        self._rate_rows(problem, n_chi)
        self._near_rows(step.near)
        self._clear_rows(problem)
        self.g_grid, self.jac_grid, self.hess_grid = (step.grids[name] for name in
                                                      ("g", "jac", "hess"))
        Jr, Jc = kernels["jac_pattern"]
        self.jac_rows = (nx * k[:, None] + Jr[None, :]).ravel()
        self.jac_cols = self.idx[:, Jc].ravel()
        Hr, Hc = kernels["hess_pattern"]
        self.hess_rows = self.idx[:, Hr].ravel()
        self.hess_cols = self.idx[:, Hc].ravel()
        if np.any(self.hess_rows < self.hess_cols):  # _local_rank is the global order
            raise SolverError("the step Hessian is not in the lower triangle")
        self._objective_hessian(problem, step, smoothing)
        # preallocated buffers: gathered unknowns, multipliers, outputs
        self._Zbuf = np.empty((N, 2 * nx + 2 + nu))
        self._g = np.empty((N, nx))
        self._jac = np.empty((N, len(Jr)))
        self._hess = np.empty((N, len(Hr)))
        self.lb, self.ub = self._variable_bounds(step)
        self.x = np.zeros(n)
        self.mult_g = np.zeros(self.m)
        self.bound_dual = np.zeros(n)   # z_U - z_L
        self.last_x = None
        self.iterations = 0
        self.monitor = None  # monitor(label, iteration, objective, infeasibility)

    def _objective_hessian(self, problem, step: _Step, smoothing: float) -> None:
        """The Hessian triplets of the objective's terms, after the steps': the
        smoothing term, the energy term, the waypoints' ``within`` rows.
        """
        N, nu, L = self.N, self.nu, self.L
        n_chi = self.nx * (N + 1)
        k = np.arange(N)
        leg = self._leg
        # the smoothing term rho E(tau) of the objective (docs/model.md section 5;
        # tr.Effort): its Hessian is diagonal, so the KKT matrix keeps the pattern of
        # the steps (a term coupling tau_k and tau_k+1 doubled the cost of a
        # factorisation at N = 16 000: docs/performance.md); Ipopt adds triplets at one
        # position
        self.smoothing = float(smoothing)
        self._effort = tr.Effort.of(problem)
        tau_idx = (L + n_chi + nu * k[:, None] + np.arange(nu)[None, :])
        if self.smoothing > 0:
            self.hess_rows = np.concatenate([self.hess_rows, tau_idx.ravel()])
            self.hess_cols = np.concatenate([self.hess_cols, tau_idx.ravel()])
        # the energy term b E = b sum_k (T_l / N_l) sum_j k_j phi(u_kj) of the objective
        # (docs/model.md section 4): Hessian on each u_kj and between u_kj and T_l
        self._a = float(problem.time_weight)
        self._b = float(problem.energy_weight)
        if self._b > 0:
            from auvplan.model.problem import power_terms

            self._power_terms = power_terms
            self._k = np.asarray(problem.power, float)
            self._ranges = np.asarray(step.tau_bounds[:, 1] - step.tau_bounds[:, 0])
            u_idx = tau_idx.ravel()
            self.hess_rows = np.concatenate([self.hess_rows, u_idx, u_idx])
            self.hess_cols = np.concatenate([self.hess_cols, u_idx, np.repeat(leg, nu)])
        if len(self._near_hess):  # d2/dchi_i2 of sum (chi_i - w_i)^2: 2 on the diagonal
            self.hess_rows = np.concatenate([self.hess_rows, self._near_hess])
            self.hess_cols = np.concatenate([self.hess_cols, self._near_hess])
        if self._clear is not None:   # the lower triangle of d2g/dp2 at each node
            self.hess_rows = np.concatenate([self.hess_rows, self._clear_hess[0]])
            self.hess_cols = np.concatenate([self.hess_cols, self._clear_hess[1]])

    def _variable_bounds(self, step: _Step) -> tuple[np.ndarray, np.ndarray]:
        """lb, ub of x = (T, chi, tau): the step's, with the boundary states and the
        waypoints at the junctions.
        """
        N, nx, L, nodes = self.N, self.nx, self.L, self.nodes
        chi_b = np.vstack([step.chi0_bounds] + [step.chi_bounds] * (N - 1)
                          + [step.chiN_bounds]).reshape(N + 1, nx, 2)
        for node, b in zip(tr.junction_nodes(nodes)[1:-1], step.junction_bounds):
            chi_b[node] = b
        bounds = np.vstack([np.tile(step.T_bounds, (L, 1)), chi_b.reshape(-1, 2),
                            np.tile(step.tau_bounds, (N, 1))])
        return bounds[:, 0].copy(), bounds[:, 1].copy()

    def _rate_rows(self, problem, n_chi):
        """The linear rows after the defects: the thrust-rate limits (docs/methods.md,
        "Thruster rate limits"), for each rated control j and interval k of leg l,
        +-(tau_k,j - tau_k-1,j) - r_j T_l / N_l <= 0, tau_-1 the mission's initial
        thrust; with waypoints, the final-time bounds on sum_l T_l.
        """
        rate = np.asarray(problem.rate_limit, float)
        u0 = np.asarray(problem.initial_thrust, float)
        self.n_defects = self.m
        rated = np.flatnonzero(np.isfinite(rate))
        rows, cols, vals, upper = [], [], [], []
        r = self.m
        for k in range(self.N):
            leg = int(self._leg[k])
            for j in rated:
                here = self.L + n_chi + self.nu * k + j
                before = here - self.nu if k > 0 else None
                for sign in (1.0, -1.0):
                    rows += [r, r]
                    cols += [here, leg]
                    vals += [sign, -rate[j] * self._inv_N[leg]]
                    if before is not None:
                        rows.append(r)
                        cols.append(before)
                        vals.append(-sign)
                    upper.append(0.0 if k > 0 else sign * u0[j])
                    r += 1
        lower = [-np.inf] * len(upper)
        T_lo, T_hi = problem.final_time_bounds
        if self.L > 1 and (np.isfinite(T_lo) or np.isfinite(T_hi)):
            # the final-time bounds over the legs: T_lo <= sum_l T_l <= T_hi
            rows += [r] * self.L
            cols += list(range(self.L))
            vals += [1.0] * self.L
            lower.append(T_lo)
            upper.append(T_hi)
            r += 1
        self.n_linear = r - self.n_defects
        self.m = r
        self._rate_jac = (np.array(rows, dtype=int), np.array(cols, dtype=int),
                          np.array(vals, float))
        self.cl = np.concatenate([np.zeros(self.n_defects), np.array(lower, float)])
        self.cu = np.concatenate([np.zeros(self.n_defects), np.array(upper, float)])

    def _near_rows(self, near):
        """The waypoints' ``within`` rows after the rate rows (docs/methods.md,
        "Waypoints"): g_q = sum_i (chi_i - w_i)^2 <= r_q^2 at the junction node of
        waypoint q.
        """
        ends = tr.junction_nodes(self.nodes)
        self._near = []   # (row, chi columns, centre)
        cols_all = []
        for q, comps, centre, upper in near:
            cols = self.L + self.nx * int(ends[q + 1]) + np.asarray(comps, int)
            self._near.append((self.m, cols, np.asarray(centre, float)))
            cols_all.append(cols)
            self.cl = np.append(self.cl, -np.inf)
            self.cu = np.append(self.cu, upper)
            self.m += 1
        self._near_hess = (np.concatenate(cols_all) if cols_all
                           else np.zeros(0, dtype=int))
        self._near_rows_idx = (np.concatenate([np.full(len(c), r) for r, c, _ in self._near])
                               if self._near else np.zeros(0, dtype=int))

    #: The lower triangle of a 3 x 3 block, (row, column) pairs.
    _TRIL = np.array([(a, b) for a in range(3) for b in range(a + 1)])

    def _clear_rows(self, problem):
        """The seabed's and the keep-out zones' rows g(p_k) <= 0 at every interior node
        after the within rows (:class:`auvplan.model.obstacles.PathConstraints`; the end
        nodes are the boundary states, checked when the mission is read).
        """
        from auvplan.model.obstacles import PathConstraints

        self._clear = PathConstraints.of(problem)
        if self._clear is None:
            return
        nodes = np.arange(1, self.N)
        self._clear_cols = self.L + self.nx * nodes[:, None] + np.arange(3)[None, :]  # (K, 3)
        c = self._clear.count
        self._clear_first = self.m
        self.m += c * len(nodes)
        self.cl = np.append(self.cl, np.full(c * len(nodes), -np.inf))
        self.cu = np.append(self.cu, np.zeros(c * len(nodes)))
        rows = self._clear_first + np.arange(c * len(nodes)).reshape(len(nodes), c)
        self._clear_jac = (np.repeat(rows[:, :, None], 3, axis=2).ravel(),
                           np.repeat(self._clear_cols[:, None, :], c, axis=1).ravel())
        tril = self._TRIL
        self._clear_hess = (self._clear_cols[:, tril[:, 0]].ravel(),
                            self._clear_cols[:, tril[:, 1]].ravel())

    def _clear_eval(self, x):
        assert self._clear is not None
        return self._clear.evaluate(x[self._clear_cols])

    def _extra(self, x):
        """The rows after the defects at x: rate rows, within rows, clearance rows."""
        rows, cols, vals = self._rate_jac
        out = np.zeros(self.m - self.n_defects)
        np.add.at(out, rows - self.n_defects, vals * x[cols])
        for r, cols, centre in self._near:
            d = x[cols] - centre
            out[r - self.n_defects] = float(d @ d)
        if self._clear is not None:
            g, _, _ = self._clear_eval(x)
            out[self._clear_first - self.n_defects:] = g.ravel()
        return out

    # -- the point and the multipliers ----------------------------------------------------
    def initialise(self, T, chi, tau, costate=None, bound_dual=None):
        """Set the start (and the multipliers of a warm start), as
        :func:`~auvplan.methods.nlp.transcription.initialise` does for a Pyomo model; T is
        the final time or the legs' durations.
        """
        self.x = np.concatenate([tr.leg_durations(T, self.nodes), np.ravel(chi),
                                 np.ravel(tau)])
        if costate is not None:  # the other rows' multipliers start at 0
            self.mult_g = np.concatenate([
                np.nan_to_num(np.ravel(np.asarray(costate, float)), nan=0.0),
                np.zeros(self.m - self.n_defects)])
        if bound_dual is not None:
            self.bound_dual = np.zeros(self.n)
            self.bound_dual[self._tau] = np.ravel(bound_dual)

    def extract(self) -> tr.Iterate:
        """The current point and multipliers as an
        :class:`~auvplan.methods.nlp.transcription.Iterate`.
        """
        N, x, nx = self.N, self.x, self.nx
        T = x[:self.L].copy()
        return tr.Iterate(float(T.sum()), x[self._chi].reshape(N + 1, nx).copy(),
                          x[self._tau].reshape(N, self.nu).copy(),
                          self.mult_g[:self.n_defects].reshape(N, nx).copy(),
                          self.bound_dual[self._tau].reshape(N, self.nu).copy(),
                          T, self.nodes)

    # -- evaluation (also used by the tests) ------------------------------------------
    def _Z(self, x):
        self._xbuf[:self.n] = x
        return np.take(self._xbuf, self.idx, out=self._Zbuf)

    def constraints_at(self, x):
        g = self.g_grid(self._g, self._Z(x)).ravel().copy()
        return g if self.m == self.n_defects else np.concatenate([g, self._extra(x)])

    def jacobian_values(self, x):
        values = self.jac_grid(self._jac, self._Z(x)).ravel().copy()
        if self.m == self.n_defects:
            return values
        near = [2.0 * (x[cols] - centre) for _, cols, centre in self._near]
        clear = [] if self._clear is None else [self._clear_eval(x)[1].ravel()]
        return np.concatenate([values, self._rate_jac[2], *near, *clear])

    def hessian_values(self, x, lam, obj_factor=1.0):
        Lam = np.ascontiguousarray(lam[:self.n_defects], float).reshape(self.N, self.nx)
        values = self.hess_grid(self._hess, self._Z(x), Lam).ravel()
        parts = [values]
        if self.smoothing > 0:
            c = obj_factor * self.smoothing * self._effort.curvature(self.N)   # (n_u,)
            parts.append(np.tile(c, self.N))
        if self._b > 0:
            _, d1, d2 = self._energy_terms(x)
            w = obj_factor * self._b * self._k * self._inv_N[self._leg][:, None]  # (N, n_u)
            parts += [(w * x[self._leg][:, None] * d2).ravel(), (w * d1).ravel()]
        if self._near:
            parts.append(2.0 * np.asarray(lam, float)[self._near_rows_idx])
        if self._clear is not None:
            _, _, H = self._clear_eval(x)                         # (K, c, 3, 3)
            mu = np.asarray(lam, float)[self._clear_first:self._clear_first + H.shape[0]
                                        * H.shape[1]].reshape(H.shape[:2])
            W = np.einsum("kc,kcab->kab", mu, H)
            parts.append(W[:, self._TRIL[:, 0], self._TRIL[:, 1]].ravel())
        return np.concatenate(parts) if len(parts) > 1 else values.copy()

    def _energy_terms(self, x):
        u = x[self._tau].reshape(self.N, self.nu)
        return self._power_terms(u, self._ranges)

    def _steps(self, x) -> np.ndarray:
        """h_k = T_l / N_l of every interval, (N,)."""
        return x[self._leg] * self._inv_N[self._leg]

    def evaluate(self, x, lam):
        """J(x), its gradient (n,), g (m,), the Jacobian (m, n) and the full Hessian of
        the Lagrangian J + lam . g (n, n) as dense arrays, assembled exactly as Ipopt
        receives them (for tests).
        """
        n, mm = self.n, self.m
        Jg = np.zeros((mm, n))
        np.add.at(Jg, self.jacobianstructure(), self.jacobian_values(x))
        Hl = np.zeros((n, n))
        np.add.at(Hl, (self.hess_rows, self.hess_cols), self.hessian_values(x, lam))
        H = Hl + Hl.T - np.diag(np.diag(Hl))
        return self.objective(x), self.gradient(x), self.constraints_at(x), Jg, H

    # -- the problem protocol of auvplan.solvers.ipopt.minimize ----------------------------
    def objective(self, x):
        J = self._a * float(np.sum(x[:self.L]))
        if self._b > 0:
            P = np.sum(self._k * self._energy_terms(x)[0], axis=1)    # (N,)
            J += self._b * float(self._steps(x) @ P)
        if self.smoothing > 0:
            J += self.smoothing * self._effort.value(x[self._tau].reshape(self.N, self.nu))
        return J

    def gradient(self, x):
        g = np.zeros(len(x))
        g[:self.L] = self._a
        if self._b > 0:
            phi, d1, _ = self._energy_terms(x)
            P = np.sum(self._k * phi, axis=1)
            np.add.at(g, self._leg, self._b * self._inv_N[self._leg] * P)
            g[self._tau] += (self._b * self._steps(x)[:, None] * self._k * d1).ravel()
        if self.smoothing > 0:  # d/dtau of rho E(tau)
            tau = x[self._tau].reshape(self.N, self.nu)
            g[self._tau] += self.smoothing * self._effort.gradient(tau).ravel()
        return g

    def constraints(self, x):
        return self.constraints_at(x)

    def jacobian(self, x):
        return self.jacobian_values(x)

    def jacobianstructure(self):
        if self.m == self.n_defects:
            return self.jac_rows, self.jac_cols
        near_rows = [np.full(len(cols), r) for r, cols, _ in self._near]
        near_cols = [cols for _, cols, _ in self._near]
        clear = ([], []) if self._clear is None else ([self._clear_jac[0]],
                                                       [self._clear_jac[1]])
        return (np.concatenate([self.jac_rows, self._rate_jac[0], *near_rows, *clear[0]]),
                np.concatenate([self.jac_cols, self._rate_jac[1], *near_cols, *clear[1]]))

    def hessian(self, x, lam, obj_factor):
        return self.hessian_values(x, lam, obj_factor)

    def hessianstructure(self):
        return self.hess_rows, self.hess_cols

    def intermediate(self, alg_mod, iter_count, obj_value, inf_pr, *args):
        self.iterations = iter_count
        if self.monitor is not None:
            self.monitor(f"N = {self.N}", iter_count, obj_value, inf_pr)
        return True

    def solve(self, warm_start=False, feasible=False):
        times = {}
        warm = None
        if warm_start:
            z = self.bound_dual
            warm = Multipliers(self.mult_g, np.maximum(-z, 0.0), np.maximum(z, 0.0))
        self.iterations = 0
        t0 = time.perf_counter()
        out = minimize(self, self.x, Bounds(self.lb, self.ub, self.cl, self.cu),
                       merge_options(self.options, warm_start, feasible=feasible), warm)
        times["ipopt"] = time.perf_counter() - t0
        self.x = self.last_x = out.x
        self.mult_g = out.mult_g
        self.bound_dual = out.mult_x_U - out.mult_x_L
        return SolveReport(
            status=out.status, ipopt_status=out.ipopt_status, iterations=self.iterations,
            objective=self.objective(out.x),
            constraint_violation=violation(out.g, self.cl, self.cu, out.x, self.lb, self.ub),
            times=times)
