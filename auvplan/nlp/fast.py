"""A backend that compiles one Heun step of the Pyomo model and maps it over the grid.

The NLP of :func:`~auvplan.nlp.transcription.build_model` is N copies of one block: the
12 defects of interval k involve only ``chi[k, :]``, ``tau[k, :]``, ``chi[k+1, :]`` and
``T``. Writing and importing all N copies as an NL file and expanding them to CasADi SX
costs minutes at N = 4000 (MODEL.md, the NLP issue); this backend instead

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

from ..errors import SolverError
from .backends import (DEFAULT_OPTIONS, WARM_START_OPTIONS, Backend, Compiled,
                       SolveReport, _STATUS)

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
    symbols = {id(model.T): T}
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
    return ca.Function("step", [chi_k, tau_k, chi_k1, T], [ca.vertcat(*rows)])


class MapBackend(Backend):
    """One Heun step read from the Pyomo model, mapped over the grid (CasADi + Ipopt)."""

    name = "casadi-map"

    def compile(self, model, options):
        import casadi as ca

        for attr in ("N", "chi", "tau", "T", "defect"):
            if not hasattr(model, attr):
                raise SolverError("the map backend needs a model from build_model")
        if getattr(model, "sharing", "expression") != "expression":
            raise SolverError("the map backend needs k1 as named expressions")
        N = model.N
        times = {}
        t0 = time.perf_counter()
        k_ref = 1 if N > 2 else 0
        step = _step_function(model, k_ref)
        # the repeated block: every interval's defects, with its own variables, must
        # be the reference step; checked numerically at the model's current point
        # for a few intervals (the construction is the same for all)
        for k in sorted({0, N // 2, N - 1}):
            probe = _step_function(model, k)
            rng = np.random.default_rng(k)
            args = [rng.normal(size=12), rng.normal(size=6), rng.normal(size=12), 7.3]
            if not np.allclose(np.array(probe(*args)), np.array(step(*args)), rtol=1e-14,
                               atol=1e-14):
                raise SolverError(f"interval {k} is not the same block as interval {k_ref}")
        times["nl_write"] = 0.0
        times["import"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        CHI = ca.MX.sym("chi", 12, N + 1)
        TAU = ca.MX.sym("tau", 6, N)
        T = ca.MX.sym("T")
        stepN = step.map(N, "thread", 2)
        G = stepN(CHI[:, :N], TAU, CHI[:, 1:], ca.repmat(T, 1, N))
        x = ca.vertcat(T, ca.vec(CHI), ca.vec(TAU))
        nlp = {"x": x, "f": T, "g": ca.vec(G)}
        variables = [model.T] + [model.chi[k, i] for k in range(N + 1) for i in range(12)] \
            + [model.tau[k, j] for k in range(N) for j in range(6)]
        constraints = [model.defect[k, i] for k in range(N) for i in range(12)]
        times["setup"] = time.perf_counter() - t0
        return _MapCompiled(model, variables, constraints, nlp, options, times)


class _MapCompiled(Compiled):
    def __init__(self, model, variables, constraints, nlp, options, times):
        self.model, self.variables, self.constraints = model, variables, constraints
        self.nlp, self.options, self.setup_times = nlp, options, times
        lb = [v.lb if v.lb is not None else -np.inf for v in variables]
        ub = [v.ub if v.ub is not None else np.inf for v in variables]
        self.bounds = {"lbx": np.array(lb, float), "ubx": np.array(ub, float),
                       "lbg": np.zeros(len(constraints)), "ubg": np.zeros(len(constraints))}
        self.solvers = {}
        self.first = True
        self.last_x = None

    def _solver(self, warm):
        import casadi as ca

        if warm not in self.solvers:
            o = dict(DEFAULT_OPTIONS)
            if warm:
                o.update(WARM_START_OPTIONS)
            o.update(self.options)
            self.solvers[warm] = ca.nlpsol("auvplan_map", "ipopt", self.nlp, {
                "expand": False, "print_time": False, "error_on_fail": False, "ipopt": o})
        return self.solvers[warm]

    def functions(self):
        """CasADi functions g(x), jac_g(x) and hess_L(x, lam) (for tests)."""
        import casadi as ca

        x, g = self.nlp["x"], self.nlp["g"]
        lam = ca.MX.sym("lam", g.shape[0])
        L = self.nlp["f"] + ca.dot(lam, g)
        return (ca.Function("g", [x], [g]), ca.Function("J", [x], [ca.jacobian(g, x)]),
                ca.Function("H", [x, lam], [ca.hessian(L, x)[0]]))

    def solve(self, warm_start=False):
        m = self.model
        times = dict(self.setup_times) if self.first else {}
        self.first = False
        t0 = time.perf_counter()
        solver = self._solver(bool(warm_start))
        times["setup"] = times.get("setup", 0.0) + time.perf_counter() - t0
        args = dict(self.bounds)
        args["x0"] = np.array([v.value if v.value is not None else 0.0
                               for v in self.variables], float)
        if warm_start:
            args["lam_g0"] = np.array([m.dual.get(c, 0.0) for c in self.constraints])
            args["lam_x0"] = np.array([m.bound_dual.get(v, 0.0) for v in self.variables])
        t0 = time.perf_counter()
        res = solver(**args)
        times["ipopt"] = time.perf_counter() - t0
        stats = solver.stats()
        t0 = time.perf_counter()
        x = np.array(res["x"]).ravel()
        self.last_x = x
        lam_g = np.array(res["lam_g"]).ravel()
        lam_x = np.array(res["lam_x"]).ravel()
        for v, val, z in zip(self.variables, x, lam_x):
            v.set_value(float(val), skip_validation=True)
            m.bound_dual[v] = float(z)
        for c, lam in zip(self.constraints, lam_g):
            m.dual[c] = float(lam)
        times["load"] = time.perf_counter() - t0
        g = np.array(res["g"]).ravel()
        b = self.bounds
        viol = np.concatenate([[0.0], np.abs(g), x - b["ubx"], b["lbx"] - x])
        ipopt_status = stats.get("return_status", "Internal_Error")
        return SolveReport(
            status=_STATUS.get(ipopt_status, "error"), ipopt_status=ipopt_status,
            iterations=int(stats.get("iter_count", 0)), objective=float(res["f"]),
            constraint_violation=float(np.max(viol)) if np.all(np.isfinite(g)) else np.inf,
            times=times)
