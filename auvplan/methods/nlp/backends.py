"""Ipopt backends for a Pyomo model, behind one interface.

A backend *compiles* the NLP of a problem on N intervals once (:meth:`Backend.compile`)
and then solves it from the start set with :meth:`Compiled.initialise` as often as
asked (:meth:`Compiled.solve`; :meth:`Compiled.extract` gives the point and the
multipliers back): the multi-start of the first grid level reuses one compilation.
The Pyomo model is the single source of the NLP: the NL and executable backends build
the full model and load the primal solution, the constraint multipliers
(``model.dual``, Ipopt's sign convention: L = f + lambda^T g) and the bound multipliers
(``model.bound_dual`` = z_U - z_L) back into it; the mapped backend builds it on two
intervals and reads the step from it.

- ``casadi-map`` (default, :mod:`.mapped`): one Heun step read from the model,
  compiled and mapped over the grid, Ipopt from ``cyipopt-wheels``.
- ``casadi``: Pyomo's NL writer, then the Ipopt bundled in
  the ``casadi`` wheel (``NlpBuilder.import_nl`` and ``nlpsol('ipopt')`` with
  ``expand=True``: the expression graph is expanded to SX, without which the Hessian
  evaluation is many times slower).
- ``ipopt``: Pyomo's ``SolverFactory('ipopt')``, where an ``ipopt`` executable is on PATH.

Status comes from Ipopt's own return status (never from Pyomo's legacy status); the
interface, the status tables, the option merge and the violation measure are those of
the solver layer, :mod:`auvplan.solvers.ipopt`.
"""
from __future__ import annotations

import io
import os
import re
import shutil
import tempfile
import time
from typing import Any

import numpy as np
import pyomo.core as pe

from auvplan.config.errors import SolverError
from auvplan.methods.nlp import transcription as tr
from auvplan.methods.nlp.interface import Backend, Compiled
from auvplan.methods.nlp.mapped import MapBackend
from auvplan.numerics import interrupt
from auvplan.solvers.ipopt import MESSAGES, SolveReport, merge_options, status_of, violation


class _PyomoBackend(Backend):
    """A backend that solves the full Pyomo model: :meth:`compile` builds it, and
    :meth:`compile_model` compiles a given one.
    """

    def compile(self, problem, N, options, smoothing=0.0):
        t0 = time.perf_counter()
        model = tr.build_model(problem, N, smoothing)
        build = time.perf_counter() - t0
        compiled = self.compile_model(model, options)
        compiled.setup_times = dict(compiled.setup_times, build=build)
        return compiled

    def compile_model(self, model, options) -> Compiled:  # pragma: no cover
        raise NotImplementedError


class _PyomoCompiled(Compiled):
    """The start and the solution are the values and suffixes of ``self.model``."""

    model: Any = None   # the Pyomo model

    def initialise(self, T, chi, tau, costate=None, bound_dual=None):
        tr.initialise(self.model, T, chi, tau, costate=costate, bound_dual=bound_dual)

    def extract(self) -> tr.Iterate:
        return tr.extract(self.model)


def _model_violation(model) -> float:
    """:func:`~auvplan.solvers.ipopt.violation` of a Pyomo model's active constraints at its
    current values.
    """
    body, lower, upper = [], [], []
    for c in model.component_data_objects(pe.Constraint, active=True):
        value = pe.value(c.body, exception=False)
        body.append(np.nan if value is None else value)
        lower.append(-np.inf if c.lower is None else pe.value(c.lower))
        upper.append(np.inf if c.upper is None else pe.value(c.upper))
    return violation(body, np.array(lower, float), np.array(upper, float))


# ----------------------------------------------------------------------------- casadi
class CasadiBackend(_PyomoBackend):
    """Pyomo NL writer -> CasADi ``import_nl`` -> Ipopt bundled with CasADi."""

    name = "casadi"

    def compile_model(self, model, options):
        """The model written as an NL file and loaded into this backend's Ipopt."""
        import casadi
        import pyomo.environ  # noqa: F401  (Pyomo's plugins, before a model is written)
        from pyomo.repn.plugins.nl_writer import NLWriter

        times: dict = {}
        t0 = time.perf_counter()
        buf = io.StringIO()
        # No symbolic labels (comments break the reader) and no presolve (every Pyomo
        # variable is then an NL variable, in info.variables order).
        info = NLWriter().write(model, buf, symbolic_solver_labels=False,
                                linear_presolve=False, scale_model=False,
                                skip_trivial_constraints=False)
        text = buf.getvalue()
        del buf
        times["nl_write"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="auvplan-") as tmp:
            path = os.path.join(tmp, "model.nl")
            with open(path, "w") as fh:
                fh.write(text)
            del text
            nl = casadi.NlpBuilder()
            nl.import_nl(path, {"verbose": False})
        times["import"] = time.perf_counter() - t0
        if len(nl.x) != len(info.variables) or len(nl.g) != len(info.constraints):
            raise SolverError("NL import does not match the Pyomo model's size")
        t0 = time.perf_counter()
        nlp = {"x": casadi.vertcat(*nl.x), "f": nl.f, "g": casadi.vertcat(*nl.g)}
        solvers = {}

        def solver(warm, feasible=False):
            key = (warm, feasible)
            if key not in solvers:
                o = merge_options(options, warm, feasible=feasible)
                solvers[key] = casadi.nlpsol("auvplan", "ipopt", nlp, {
                    "expand": True, "print_time": False, "error_on_fail": False,
                    "ipopt": o})
            return solvers[key]

        # the Ipopt solver (expansion to SX, derivative graphs) is built at the first
        # solve, cold or warm, so that a warm-started level pays for one set-up only
        times["setup"] = time.perf_counter() - t0
        return _CasadiCompiled(model, info, nl, nlp, solver, times)


class _CasadiCompiled(_PyomoCompiled):
    def __init__(self, model, info, nl, nlp, solver, times):
        self.model, self.info, self.solver, self.setup_times = model, info, solver, times
        # the imported NLP (tests evaluate it)
        self._x, self._f, self._g = nlp["x"], nlp["f"], nlp["g"]
        self.bounds = {"lbx": np.array(nl.x_lb), "ubx": np.array(nl.x_ub),
                       "lbg": np.array(nl.g_lb), "ubg": np.array(nl.g_ub)}
        self.last_x = None

    def nl_residuals(self, x) -> np.ndarray:
        """The constraint bodies as CasADi read them from the NL file, minus their
        upper bounds, at the NL-ordered point ``x`` (for checks against Pyomo).
        """
        import casadi

        g = casadi.Function("g", [self._x], [self._g])
        return np.array(g(x)).ravel() - self.bounds["ubg"]

    def solve(self, warm_start=False, feasible=False):
        m, info = self.model, self.info
        times: dict = {}
        t0 = time.perf_counter()
        solver = self.solver(bool(warm_start), bool(feasible))
        times["setup"] = times.get("setup", 0.0) + time.perf_counter() - t0
        args = dict(self.bounds)
        args["x0"] = np.array([v.value if v.value is not None else 0.0
                               for v in info.variables], float)
        if warm_start:
            args["lam_g0"] = np.array([m.dual.get(c, 0.0) for c in info.constraints], float)
            args["lam_x0"] = np.array([m.bound_dual.get(v, 0.0) for v in info.variables],
                                      float)
        t0 = time.perf_counter()
        res = solver(**args)
        interrupt.check()
        times["ipopt"] = time.perf_counter() - t0
        stats = solver.stats()
        t0 = time.perf_counter()
        x = np.array(res["x"]).ravel()
        self.last_x = x  # what Ipopt returned, in NL variable order (tests compare)
        lam_g = np.array(res["lam_g"]).ravel()
        lam_x = np.array(res["lam_x"]).ravel()
        for v, val, z in zip(info.variables, x, lam_x):
            v.set_value(float(val), skip_validation=True)
            m.bound_dual[v] = float(z)
        for c, lam in zip(info.constraints, lam_g):
            m.dual[c] = float(lam)
        times["load"] = time.perf_counter() - t0
        ipopt_status = stats.get("return_status", "Internal_Error")
        b = self.bounds
        return SolveReport(
            status=status_of(ipopt_status), ipopt_status=ipopt_status,
            iterations=int(stats.get("iter_count", 0)), objective=float(res["f"]),
            constraint_violation=violation(np.array(res["g"]).ravel(), b["lbg"], b["ubg"],
                                           x, b["lbx"], b["ubx"]),
            times=times)


# ----------------------------------------------------------------------------- ipopt
class IpoptExecutableBackend(_PyomoBackend):
    """Pyomo's ``SolverFactory('ipopt')``: an ``ipopt`` executable on PATH."""

    name = "ipopt"

    @staticmethod
    def available() -> bool:
        """Whether an ``ipopt`` executable is on PATH."""
        return shutil.which("ipopt") is not None

    def compile_model(self, model, options):
        """The model written as an NL file and loaded into this backend's Ipopt."""
        if not self.available():
            raise SolverError("no 'ipopt' executable on PATH (use --solver casadi)")
        for name in ("ipopt_zL_out", "ipopt_zU_out"):
            if not hasattr(model, name):
                model.add_component(name, pe.Suffix(direction=pe.Suffix.IMPORT))
        for name in ("ipopt_zL_in", "ipopt_zU_in"):
            if not hasattr(model, name):
                model.add_component(name, pe.Suffix(direction=pe.Suffix.EXPORT))
        return _ExecutableCompiled(model, dict(options))


class _ExecutableCompiled(_PyomoCompiled):
    def __init__(self, model, options):
        self.model, self.options = model, options

    def solve(self, warm_start=False, feasible=False):
        import pyomo.environ  # noqa: F401  (Pyomo's plugins: its solvers, the NL writer)

        m = self.model
        opt = pyomo.environ.SolverFactory("ipopt")
        opts = merge_options(self.options, warm_start, drop=("sb",), feasible=feasible)
        if warm_start:
            for v, z in m.bound_dual.items():
                m.ipopt_zL_in[v] = max(-z, 0.0)
                m.ipopt_zU_in[v] = max(z, 0.0)
            # AMPL convention: duals of the Lagrangian f - y^T g
            saved = dict(m.dual.items())
            for c, lam in saved.items():
                m.dual[c] = -lam
        with tempfile.TemporaryDirectory(prefix="auvplan-") as tmp:
            log = os.path.join(tmp, "ipopt.log")
            opts["output_file"] = log
            opts["file_print_level"] = 5
            opt.options.update(opts)
            t0 = time.perf_counter()
            results = opt.solve(m, tee=False, load_solutions=False,
                                symbolic_solver_labels=False)
            elapsed = time.perf_counter() - t0
            text = open(log).read() if os.path.exists(log) else ""
        message = str(results.solver.message or "")
        ipopt_status = next((s for msg, s in MESSAGES.items() if msg in message),
                            "Internal_Error")
        t0 = time.perf_counter()
        m.solutions.load_from(results)
        for c in list(m.dual.keys()):
            m.dual[c] = -m.dual[c]
        for v in m.component_data_objects(pe.Var):
            zl = m.ipopt_zL_out.get(v, 0.0)
            zu = m.ipopt_zU_out.get(v, 0.0)
            m.bound_dual[v] = float(-zu - zl) if zu or zl else 0.0
        iters = re.search(r"Number of Iterations\.*:\s*(\d+)", text)
        return SolveReport(
            status=status_of(ipopt_status), ipopt_status=ipopt_status,
            iterations=int(iters.group(1)) if iters else -1,
            objective=float(pe.value(m.final_time)),
            constraint_violation=_model_violation(m),
            times={"ipopt": elapsed, "load": time.perf_counter() - t0})


BACKENDS = {"casadi-map": MapBackend, "casadi": CasadiBackend,
            "ipopt": IpoptExecutableBackend}


def get_backend(name: str) -> Backend:
    """The backend called ``name`` (``casadi``, ``casadi-map`` or ``ipopt``)."""
    try:
        return BACKENDS[name]()
    except KeyError:
        raise SolverError(f"unknown solver backend {name!r}") from None
