"""Ipopt backends for a Pyomo model, behind one interface.

A backend *compiles* a Pyomo model once (:meth:`Backend.compile`) and then solves it
from the model's current values as often as asked (:meth:`Compiled.solve`): the
multi-start of the first grid level reuses one compilation. Every backend reads the
problem from the Pyomo model and loads the primal solution, the constraint multipliers
(``model.dual``, Ipopt's sign convention: L = f + lambda^T g) and the bound multipliers
(``model.bound_dual`` = z_U - z_L) back into it. The model is the single source of truth.

- ``casadi`` (default, always available): Pyomo's NL writer, then the Ipopt bundled in
  the ``casadi`` wheel (``NlpBuilder.import_nl`` and ``nlpsol('ipopt')`` with
  ``expand=True``: the expression graph is expanded to SX, without which the Hessian
  evaluation is ~25x slower).
- ``ipopt``: Pyomo's ``SolverFactory('ipopt')``, where an ``ipopt`` executable is on PATH.

Status comes from Ipopt's own return status (never from Pyomo's legacy status).
"""
from __future__ import annotations

import io
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np
import pyomo.environ as pe

from .. import interrupt
from ..errors import SolverError
from ..result import CONVERGED

#: Ipopt return status -> auvplan status.
_STATUS = {
    "Solve_Succeeded": "optimal",
    "Solved_To_Acceptable_Level": "acceptable",
    "Infeasible_Problem_Detected": "infeasible",
    "Maximum_Iterations_Exceeded": "not_converged",
    "Maximum_CpuTime_Exceeded": "not_converged",
    "Maximum_WallTime_Exceeded": "not_converged",
    "Restoration_Failed": "not_converged",
    "Search_Direction_Becomes_Too_Small": "not_converged",
    "Diverging_Iterates": "not_converged",
    "User_Requested_Stop": "not_converged",
    "Feasible_Point_Found": "not_converged",
    "Error_In_Step_Computation": "error",
    "Invalid_Number_Detected": "error",
    "Not_Enough_Degrees_Of_Freedom": "error",
    "Invalid_Problem_Definition": "error",
    "Invalid_Option": "error",
    "Unrecoverable_Exception": "error",
    "NonIpopt_Exception_Thrown": "error",
    "Insufficient_Memory": "error",
    "Internal_Error": "error",
}
#: Ipopt's integer return codes (cyipopt's ``info['status']``) -> return status.
RETURN_CODES = {
    0: "Solve_Succeeded",
    1: "Solved_To_Acceptable_Level",
    2: "Infeasible_Problem_Detected",
    3: "Search_Direction_Becomes_Too_Small",
    4: "Diverging_Iterates",
    5: "User_Requested_Stop",
    6: "Feasible_Point_Found",
    -1: "Maximum_Iterations_Exceeded",
    -2: "Restoration_Failed",
    -3: "Error_In_Step_Computation",
    -4: "Maximum_CpuTime_Exceeded",
    -5: "Maximum_WallTime_Exceeded",
    -10: "Not_Enough_Degrees_Of_Freedom",
    -11: "Invalid_Problem_Definition",
    -12: "Invalid_Option",
    -13: "Invalid_Number_Detected",
    -100: "Unrecoverable_Exception",
    -101: "NonIpopt_Exception_Thrown",
    -102: "Insufficient_Memory",
    -199: "Internal_Error",
}


def from_return_code(code: int) -> tuple:
    """(Ipopt return status, auvplan status) of an integer return code (cyipopt)."""
    name = RETURN_CODES.get(int(code), "Internal_Error")
    return name, _STATUS.get(name, "error")


#: Messages of the Ipopt executable (AMPL interface) -> Ipopt return status.
_MESSAGES = {
    "Optimal Solution Found": "Solve_Succeeded",
    "Solved To Acceptable Level": "Solved_To_Acceptable_Level",
    "Converged to a locally infeasible point": "Infeasible_Problem_Detected",
    "Maximum Number of Iterations Exceeded": "Maximum_Iterations_Exceeded",
    "Maximum CPU Time Exceeded": "Maximum_CpuTime_Exceeded",
    "Maximum wallclock time exceeded": "Maximum_WallTime_Exceeded",
    "Restoration Phase Failed": "Restoration_Failed",
    "Search Direction is becoming Too Small": "Search_Direction_Becomes_Too_Small",
    "Iterates diverging": "Diverging_Iterates",
    "Invalid number in NLP function or derivative detected": "Invalid_Number_Detected",
    "Error in step computation": "Error_In_Step_Computation",
}

#: Options of every solve; user options override them.
DEFAULT_OPTIONS = {
    "tol": 1e-8,
    "mu_strategy": "adaptive",
    "honor_original_bounds": "yes",
    "fixed_variable_treatment": "make_parameter",
    "print_level": 0,
    "sb": "yes",
}
#: Options of a primal-dual warm start (see the NLP issue: costate and bound multipliers
#: carried over, the barrier started small so that bang arcs stay on their bounds).
WARM_START_OPTIONS = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "mu_init": 1e-7,
}


@dataclass
class SolveReport:
    """What one Ipopt solve returned.

    Attributes
    ----------
    status : str
        ``optimal``, ``acceptable``, ``not_converged``, ``infeasible`` or ``error``.
    ipopt_status : str
        Ipopt's own return status, e.g. ``Solve_Succeeded``.
    iterations : int
    objective : float
    constraint_violation : float
        Largest absolute constraint residual at the returned point.
    times : dict
        Wall time per stage, s: ``nl_write``, ``import``, ``setup`` (compilation),
        ``ipopt`` and ``load``.
    """

    status: str
    ipopt_status: str
    iterations: int
    objective: float
    constraint_violation: float
    times: dict = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.status in CONVERGED


class Compiled:
    """A model compiled for a backend; :meth:`solve` solves it from the current values.

    ``monitor``, if set, is called as ``monitor(label, iteration, objective,
    infeasibility)`` by backends that see Ipopt's iterations.
    """

    monitor = None

    def solve(self, warm_start: bool = False) -> SolveReport:  # pragma: no cover
        raise NotImplementedError


class Backend:
    """An Ipopt backend. Subclasses implement :meth:`compile`."""

    name = "?"

    def compile(self, model: pe.ConcreteModel, options: dict) -> Compiled:  # pragma: no cover
        raise NotImplementedError

    @staticmethod
    def available() -> bool:
        return True


def _violation(model) -> float:
    worst = 0.0
    for c in model.component_data_objects(pe.Constraint, active=True):
        body = pe.value(c.body, exception=False)
        if body is None or not np.isfinite(body):
            return float("inf")
        if c.upper is not None:
            worst = max(worst, body - pe.value(c.upper))
        if c.lower is not None:
            worst = max(worst, pe.value(c.lower) - body)
    return float(worst)


# ----------------------------------------------------------------------------- casadi
class CasadiBackend(Backend):
    """Pyomo NL writer -> CasADi ``import_nl`` -> Ipopt bundled with CasADi."""

    name = "casadi"

    def compile(self, model, options):
        import casadi
        from pyomo.repn.plugins.nl_writer import NLWriter

        times = {}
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

        def solver(warm):
            if warm not in solvers:
                o = dict(DEFAULT_OPTIONS)
                if warm:
                    o.update(WARM_START_OPTIONS)
                o.update(options)
                solvers[warm] = casadi.nlpsol("auvplan", "ipopt", nlp, {
                    "expand": True, "print_time": False, "error_on_fail": False,
                    "ipopt": o})
            return solvers[warm]

        # the Ipopt solver (expansion to SX, derivative graphs) is built at the first
        # solve, cold or warm, so that a warm-started level pays for one set-up only
        times["setup"] = time.perf_counter() - t0
        return _CasadiCompiled(model, info, nl, nlp, solver, times)


class _CasadiCompiled(Compiled):
    def __init__(self, model, info, nl, nlp, solver, times):
        self.model, self.info, self.solver, self.setup_times = model, info, solver, times
        self._x, self._g = nlp["x"], nlp["g"]  # the imported NLP (tests evaluate it)
        self.bounds = {"lbx": np.array(nl.x_lb), "ubx": np.array(nl.x_ub),
                       "lbg": np.array(nl.g_lb), "ubg": np.array(nl.g_ub)}
        self.first = True
        self.last_x = None

    def nl_residuals(self, x) -> np.ndarray:
        """The constraint bodies as CasADi read them from the NL file, minus their
        upper bounds, at the NL-ordered point ``x`` (for checks against Pyomo)."""
        import casadi

        g = casadi.Function("g", [self._x], [self._g])
        return np.array(g(x)).ravel() - self.bounds["ubg"]

    def solve(self, warm_start=False):
        m, info = self.model, self.info
        times = dict(self.setup_times) if self.first else {}
        self.first = False
        t0 = time.perf_counter()
        solver = self.solver(bool(warm_start))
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
        g = np.array(res["g"]).ravel()
        b = self.bounds
        viol = np.concatenate([[0.0], g - b["ubg"], b["lbg"] - g, x - b["ubx"], b["lbx"] - x])
        return SolveReport(
            status=_STATUS.get(ipopt_status, "error"), ipopt_status=ipopt_status,
            iterations=int(stats.get("iter_count", 0)), objective=float(res["f"]),
            constraint_violation=float(np.max(viol)) if np.all(np.isfinite(g)) else np.inf,
            times=times)


# ----------------------------------------------------------------------------- ipopt
class IpoptExecutableBackend(Backend):
    """Pyomo's ``SolverFactory('ipopt')``: an ``ipopt`` executable on PATH."""

    name = "ipopt"

    @staticmethod
    def available() -> bool:
        return shutil.which("ipopt") is not None

    def compile(self, model, options):
        if not self.available():
            raise SolverError("no 'ipopt' executable on PATH (use --solver casadi)")
        for name in ("ipopt_zL_out", "ipopt_zU_out"):
            if not hasattr(model, name):
                model.add_component(name, pe.Suffix(direction=pe.Suffix.IMPORT))
        for name in ("ipopt_zL_in", "ipopt_zU_in"):
            if not hasattr(model, name):
                model.add_component(name, pe.Suffix(direction=pe.Suffix.EXPORT))
        return _ExecutableCompiled(model, dict(options))


class _ExecutableCompiled(Compiled):
    def __init__(self, model, options):
        self.model, self.options = model, options

    def solve(self, warm_start=False):
        m = self.model
        opt = pe.SolverFactory("ipopt")
        opts = dict(DEFAULT_OPTIONS)
        opts.pop("sb", None)
        if warm_start:
            opts.update(WARM_START_OPTIONS)
        opts.update(self.options)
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
        ipopt_status = next((s for msg, s in _MESSAGES.items() if msg in message),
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
            status=_STATUS.get(ipopt_status, "error"), ipopt_status=ipopt_status,
            iterations=int(iters.group(1)) if iters else -1,
            objective=float(pe.value(m.final_time)),
            constraint_violation=_violation(m),
            times={"ipopt": elapsed, "load": time.perf_counter() - t0})


def _map_backend():
    from .fast import MapBackend  # imports this module

    return MapBackend()


BACKENDS = {"casadi": CasadiBackend, "ipopt": IpoptExecutableBackend,
            "casadi-map": _map_backend}


def get_backend(name: str) -> Backend:
    """The backend called ``name`` (``casadi``, ``casadi-map`` or ``ipopt``)."""
    try:
        return BACKENDS[name]()
    except KeyError:
        raise SolverError(f"unknown solver backend {name!r}") from None
