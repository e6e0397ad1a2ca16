"""A backend that compiles one Heun step of the Pyomo model and maps it over the grid.

The NLP of :func:`~auvplan.nlp.transcription.build_model` is N copies of one block: the
12 defects of interval k involve only ``chi[k, :]``, ``tau[k, :]``, ``chi[k+1, :]`` and
``T``. Writing and importing all N copies as an NL file and expanding them to CasADi SX
costs minutes at N = 4000 (measured: README, "Performance"); this backend instead

1. reads the defect expressions of one interval *from the Pyomo model* and converts
   them into a CasADi SX function ``step(chi_k, tau_k, chi_k1, T)`` (a walk over the
   Pyomo expression tree: the model stays the source of truth, and the physics is
   not re-derived);
2. checks that every interval's defects have the same variables pattern;
3. evaluates ``step.map(N)`` over the whole grid inside one MX graph, so CasADi
   differentiates one step (Jacobian and Hessian blocks) instead of N;
4. takes bounds and starting values from the Pyomo variables, and loads the solution
   and the multipliers back into the model, as the other backends do.

A test compares its constraints, Jacobian and Hessian of the Lagrangian with the NL
path at a random point.
"""
from __future__ import annotations

import time

import numpy as np
import pyomo.environ as pe
from pyomo.core.expr.numvalue import native_numeric_types

from .. import interrupt
from ..errors import SolverError
from ..ipopt import Backend, Compiled, SolveReport, merge_options, minimize, violation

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
        args = [conv(a) for a in e.args]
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
    """CasADi ``step(chi_k, tau_k, chi_k1, T) -> defect_k`` read from the model."""
    import casadi as ca

    chi_k = ca.SX.sym("chi_k", 12)
    tau_k = ca.SX.sym("tau_k", 6)
    chi_k1 = ca.SX.sym("chi_k1", 12)
    T = ca.SX.sym("T")
    inv_N = ca.SX.sym("inv_N")
    symbols = {id(model.T): T, id(model.inv_N): inv_N}
    for i in range(12):
        symbols[id(model.chi[k, i])] = chi_k[i]
        symbols[id(model.chi[k + 1, i])] = chi_k1[i]
    for j in range(6):
        symbols[id(model.tau[k, j])] = tau_k[j]
    cache = {}
    rows = []
    for i in range(12):
        c = model.defect[k, i]
        rows.append(pyomo_to_casadi(c.body, symbols, cache) - pe.value(c.upper))
    return ca.Function("step", [chi_k, tau_k, chi_k1, T, inv_N], [ca.vertcat(*rows)])


#: Rank of each local unknown z = (chi_k, tau_k, chi_k1, T) in the global ordering
#: (T, chi_0..chi_N, tau_0..tau_N-1) of :class:`_MapCompiled`: the same for every k.
_LOCAL_RANK = np.array(list(range(12)) + [100 + j for j in range(6)]
                       + [12 + i for i in range(12)] + [-1])


def _step_derivatives(step):
    """Sparse Jacobian and Lagrangian-Hessian kernels of one step.

    Returns
    -------
    dict
        ``g(z) -> (12,)``, ``jac(z) -> nnz values`` and ``hess(z, lam) -> values`` of
        the lower triangle (in the global ordering, :data:`_LOCAL_RANK`) of the
        Hessian of ``lam . g``, and their local (row, col) patterns, with
        z = (chi_k, tau_k, chi_k1, T, 1/N) of length 32, differentiated in its first
        31 entries (1/N is a parameter: one kernel serves every grid).
    """
    import casadi as ca

    z = ca.SX.sym("z", 32)
    lam = ca.SX.sym("lam", 12)
    g = step(z[0:12], z[12:18], z[18:30], z[30], z[31])
    J = ca.jacobian(g, z[:31])
    H = ca.hessian(ca.dot(lam, g), z[:31])[0]
    Jsp, Hsp = J.sparsity(), H.sparsity()
    Jr, Jc = Jsp.get_triplet()
    Hr, Hc = (np.array(a) for a in Hsp.get_triplet())
    keep = np.flatnonzero(_LOCAL_RANK[Hr] >= _LOCAL_RANK[Hc])  # Ipopt takes one triangle
    return {
        "g": ca.Function("g_step", [z], [g]),
        "jac": ca.Function("jac_step", [z], [J.nz[:]]),
        "hess": ca.Function("hess_step", [z, lam], [H.nz[keep.tolist()]]),
        "jac_pattern": (np.array(Jr), np.array(Jc)),
        "hess_pattern": (Hr[keep], Hc[keep]),
    }


class MapBackend(Backend):
    """One Heun step read from the Pyomo model; its derivatives mapped over the grid.

    Ipopt (:func:`auvplan.ipopt.minimize`) gets the constraints, the sparse Jacobian and the sparse
    Hessian of the Lagrangian as triplets assembled from N evaluations of one compiled
    step (``Function.map``), instead of a symbolic graph of the whole grid.
    """

    name = "casadi-map"

    def compile(self, model, options):
        for attr in ("N", "chi", "tau", "T", "defect"):
            if not hasattr(model, attr):
                raise SolverError("the map backend needs a model from build_model")
        if (model.nx, model.nu) != (12, 6):
            raise SolverError("the map backend is written for the 12-state vehicle")
        N = model.N
        times = {"nl_write": 0.0}
        t0 = time.perf_counter()
        k_ref = 1 if N > 2 else 0
        step = _step_function(model, k_ref)
        # the repeated block: other intervals, read from the model with their own
        # variables, must be the same function (checked at random arguments)
        for k in sorted({0, N // 2, N - 1} - {k_ref}):
            probe = _step_function(model, k)
            rng = np.random.default_rng(k)
            args = [rng.normal(size=12), rng.normal(size=6), rng.normal(size=12), 7.3,
                    1.0 / N]
            if not np.allclose(np.array(probe(*args)), np.array(step(*args)), rtol=1e-14,
                               atol=1e-14):
                raise SolverError(f"interval {k} is not the same block as interval {k_ref}")
        times["import"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        kernels = _step_derivatives(step)
        compiled = _MapCompiled(model, kernels, options)
        times["setup"] = time.perf_counter() - t0
        compiled.setup_times = times
        return compiled


class _MapCompiled(Compiled):
    """Triplet assembly of the grid's NLP from step kernels evaluated over the grid
    (:func:`~auvplan.kernels.grid_function`: one compiled C loop per evaluation, into
    preallocated arrays), for :func:`auvplan.ipopt.minimize`."""

    def __init__(self, model, kernels, options):
        from ..kernels import grid_function

        N = model.N
        self.model, self.options, self.N = model, options, N
        self.pyomo_vars = [model.T] + [model.chi[k, i] for k in range(N + 1)
                                      for i in range(12)] \
            + [model.tau[k, j] for k in range(N) for j in range(6)]
        self.pyomo_cons = [model.defect[k, i] for k in range(N) for i in range(12)]
        n_chi = 12 * (N + 1)
        k = np.arange(N)
        n = 1 + n_chi + 6 * N
        # global index of each local entry z = (chi_k, tau_k, chi_k1, T, 1/N): (N, 32);
        # 1/N is read from one entry past the unknowns
        self.idx = np.vstack([1 + 12 * k + i for i in range(12)]
                             + [1 + n_chi + 6 * k + j for j in range(6)]
                             + [1 + 12 * (k + 1) + i for i in range(12)]
                             + [np.zeros(N, dtype=int), np.full(N, n)]).T.copy()
        self._xbuf = np.empty(n + 1)
        self._xbuf[n] = 1.0 / N
        self.g_grid = grid_function(kernels["g"])
        self.jac_grid = grid_function(kernels["jac"])
        self.hess_grid = grid_function(kernels["hess"])
        Jr, Jc = kernels["jac_pattern"]
        self.jac_rows = (12 * k[:, None] + Jr[None, :]).ravel()
        self.jac_cols = self.idx[:, Jc].ravel()
        Hr, Hc = kernels["hess_pattern"]
        self.hess_rows = self.idx[:, Hr].ravel()
        self.hess_cols = self.idx[:, Hc].ravel()
        if np.any(self.hess_rows < self.hess_cols):  # _LOCAL_RANK is the global order
            raise SolverError("the step Hessian is not in the lower triangle")
        # preallocated buffers: gathered unknowns, multipliers, outputs
        self._Zbuf = np.empty((N, 32))
        self._g = np.empty((N, 12))
        self._jac = np.empty((N, len(Jr)))
        self._hess = np.empty((N, len(Hr)))
        lb = [v.lb if v.lb is not None else -np.inf for v in self.pyomo_vars]
        ub = [v.ub if v.ub is not None else np.inf for v in self.pyomo_vars]
        self.lb, self.ub = np.array(lb, float), np.array(ub, float)
        self.last_x = None
        self.iterations = 0
        self.monitor = None  # monitor(label, iteration, objective, infeasibility)

    # -- evaluation (also used by the tests) ------------------------------------------
    def _Z(self, x):
        self._xbuf[:-1] = x
        return np.take(self._xbuf, self.idx, out=self._Zbuf)

    def constraints_at(self, x):
        return self.g_grid(self._g, self._Z(x)).ravel().copy()

    def jacobian_values(self, x):
        return self.jac_grid(self._jac, self._Z(x)).ravel().copy()

    def hessian_values(self, x, lam):
        L = np.ascontiguousarray(lam, float).reshape(self.N, 12)
        return self.hess_grid(self._hess, self._Z(x), L).ravel().copy()

    def evaluate(self, x, lam):
        """g (m,), Jacobian (m, n) and the full Hessian of lam . g (n, n) as dense
        arrays, assembled exactly as Ipopt receives them (for tests)."""
        n, mm = len(self.pyomo_vars), len(self.pyomo_cons)
        J = np.zeros((mm, n))
        np.add.at(J, (self.jac_rows, self.jac_cols), self.jacobian_values(x))
        Hl = np.zeros((n, n))
        np.add.at(Hl, (self.hess_rows, self.hess_cols), self.hessian_values(x, lam))
        H = Hl + Hl.T - np.diag(np.diag(Hl))
        return self.constraints_at(x), J, H

    # -- the problem protocol of auvplan.ipopt.minimize ----------------------------
    def objective(self, x):
        return float(x[0])

    def gradient(self, x):
        g = np.zeros(len(x))
        g[0] = 1.0
        return g

    def constraints(self, x):
        return self.constraints_at(x)

    def jacobian(self, x):
        return self.jacobian_values(x)

    def jacobianstructure(self):
        return self.jac_rows, self.jac_cols

    def hessian(self, x, lam, obj_factor):
        return self.hessian_values(x, lam)

    def hessianstructure(self):
        return self.hess_rows, self.hess_cols

    def intermediate(self, alg_mod, iter_count, obj_value, inf_pr, *args):
        self.iterations = iter_count
        if self.monitor is not None:
            self.monitor(f"N = {self.N}", iter_count, obj_value, inf_pr)
        return not interrupt.pending()  # False stops Ipopt

    def solve(self, warm_start=False):
        m = self.model
        times = {}
        x0 = np.array([v.value if v.value is not None else 0.0 for v in self.pyomo_vars])
        mm = len(self.pyomo_cons)
        zeros = np.zeros(mm)
        warm = {}
        if warm_start:
            z = np.array([m.bound_dual.get(v, 0.0) for v in self.pyomo_vars])
            warm = {"mult_g": np.array([m.dual.get(c, 0.0) for c in self.pyomo_cons]),
                    "mult_x_L": np.maximum(-z, 0.0), "mult_x_U": np.maximum(z, 0.0)}
        self.iterations = 0
        t0 = time.perf_counter()
        out = minimize(self, x0, self.lb, self.ub, zeros, zeros,
                       merge_options(self.options, warm_start), **warm)
        interrupt.check()
        times["ipopt"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        x = out.x
        self.last_x = x
        lam_x = out.mult_x_U - out.mult_x_L
        for v, val, zz in zip(self.pyomo_vars, x, lam_x):
            v.set_value(float(val), skip_validation=True)
            m.bound_dual[v] = float(zz)
        for c, lam in zip(self.pyomo_cons, out.mult_g):
            m.dual[c] = float(lam)
        times["load"] = time.perf_counter() - t0
        return SolveReport(
            status=out.status, ipopt_status=out.ipopt_status, iterations=self.iterations,
            objective=float(x[0]),
            constraint_violation=violation(out.g, zeros, zeros, x, self.lb, self.ub),
            times=times)
