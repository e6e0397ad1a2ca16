"""The solver layer: one way to call Ipopt, its statuses, its options and its report.

Every NLP backend (:mod:`auvplan.nlp.backends`, :mod:`auvplan.nlp.mapped`) and STPP
(:mod:`auvplan.stpp.method`) go through this module:

- :data:`STATUS`, :data:`RETURN_CODES`, :data:`MESSAGES`: Ipopt's return status in its
  three spellings (name, integer code, message of the executable) and auvplan's status;
- :func:`merge_options`: defaults, then the warm-start options, then the user's;
- :func:`minimize`: Ipopt on a problem object with the ``cyipopt`` protocol
  (``objective``, ``gradient``, ``constraints``, ``jacobian``, ``jacobianstructure``,
  ``hessian``, ``hessianstructure``, ``intermediate``), returning an
  :class:`IpoptOutcome`;
- :func:`violation`: the constraint violation measure every report uses;
- :class:`SolveReport`, :class:`Compiled`, :class:`Backend`: the backend interface.

:func:`minimize` calls the Ipopt library of the ``cyipopt-wheels`` distribution
through its C interface (``IpStdCInterface``, with ctypes callbacks that copy whole
arrays into Ipopt's buffers). ``cyipopt``'s own callbacks copy the Jacobian and the
Hessian element by element in Python (measured: 6 ms per call at 80 k nonzeros, against
0.7 ms for the compiled kernels that compute them). Where that library is not found,
:func:`minimize` uses ``cyipopt.Problem``: the same Ipopt, the same numbers, slower.
This module does not import Pyomo.
"""
from __future__ import annotations

import ctypes
import glob
import importlib.util
import os
from dataclasses import dataclass, field, replace

import numpy as np

from . import interrupt
from .result import CONVERGED

#: Ipopt return status -> auvplan status.
STATUS = {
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
#: Ipopt's integer return codes (``ApplicationReturnStatus``) -> return status.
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
#: Messages of the Ipopt executable (AMPL interface) -> Ipopt return status.
MESSAGES = {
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


def status_of(ipopt_status: str) -> str:
    """auvplan's status of an Ipopt return status (``error`` if unknown)."""
    return STATUS.get(ipopt_status, "error")


def from_return_code(code: int) -> tuple:
    """(Ipopt return status, auvplan status) of an integer return code."""
    name = RETURN_CODES.get(int(code), "Internal_Error")
    return name, status_of(name)


#: Options of every solve of the time-optimal NLP; user options override them.
DEFAULT_OPTIONS = {
    "tol": 1e-8,
    "mu_strategy": "adaptive",
    "honor_original_bounds": "yes",
    "fixed_variable_treatment": "make_parameter",
    "print_level": 0,
    "sb": "yes",
}
#: Options of a primal-dual warm start (costate and bound multipliers carried over,
#: the barrier started small so that bang arcs stay on their bounds;
#: docs/methods.md, "Grid refinement").
WARM_START_OPTIONS = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "mu_init": 1e-7,
}


def merge_options(user: dict, warm_start: bool = False, defaults: dict | None = None,
                  drop: tuple = ()) -> dict:
    """The options of one solve: ``defaults`` (:data:`DEFAULT_OPTIONS`), then
    :data:`WARM_START_OPTIONS` for a warm start, then ``user``; keys in ``drop`` removed
    (e.g. ``sb``, which the executable does not take)."""
    opts = dict(DEFAULT_OPTIONS if defaults is None else defaults)
    if warm_start:
        opts.update(WARM_START_OPTIONS)
    opts.update(user)
    for key in drop:
        opts.pop(key, None)
    return opts


def violation(g, cl, cu, x=None, lb=None, ub=None) -> float:
    """Largest violation of ``cl <= g <= cu`` (and of ``lb <= x <= ub`` if given);
    inf if g holds a NaN or inf."""
    g = np.asarray(g, float)
    if not np.all(np.isfinite(g)):
        return float("inf")
    parts = [[0.0], g - cu, cl - g]
    if x is not None:
        parts += [np.asarray(x, float) - ub, lb - np.asarray(x, float)]
    return float(np.max(np.concatenate(parts)))


# ------------------------------------------------------------------ the backend interface
@dataclass
class SolveReport:
    """What one Ipopt solve of a compiled model returned.

    Attributes
    ----------
    status : str
        ``optimal``, ``acceptable``, ``not_converged``, ``infeasible`` or ``error``.
    ipopt_status : str
        Ipopt's own return status, e.g. ``Solve_Succeeded``.
    iterations : int
    objective : float
    constraint_violation : float
        Largest absolute constraint residual at the returned point (:func:`violation`).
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
    """The NLP of a problem on one grid, compiled for a backend.

    Subclass contract: :meth:`initialise` sets the start (T, states (N + 1, 12),
    thrusts (N, 6)) and, for a warm start, the defect multipliers (N, 12) and the
    thrust-bound multipliers z_U - z_L (N, 6); :meth:`solve` solves from it and
    returns a :class:`SolveReport`, after which :meth:`extract` gives the point and
    the multipliers (an :class:`auvplan.nlp.transcription.Iterate`) and the next
    :meth:`solve` starts from them. ``monitor``, if set, is called as ``monitor(label,
    iteration, objective, infeasibility)`` by backends that see Ipopt's iterations.
    ``setup_times`` holds the wall times of the compilation (s, by stage), which a
    report's ``times`` do not repeat.
    """

    monitor = None
    setup_times: dict = {}

    def initialise(self, T, chi, tau, costate=None, bound_dual=None):  # pragma: no cover
        raise NotImplementedError

    def solve(self, warm_start: bool = False) -> SolveReport:  # pragma: no cover
        raise NotImplementedError

    def extract(self):  # pragma: no cover
        raise NotImplementedError


class Backend:
    """An Ipopt backend of the Pyomo model. Subclasses implement :meth:`compile`."""

    name = "?"

    def compile(self, problem, N: int, options: dict,
                smoothing: float = 0.0) -> Compiled:  # pragma: no cover
        """The NLP of ``problem`` on N intervals, compiled (``setup_times`` says what it
        took: ``build``, ``nl_write``, ``import``, ``setup``); ``smoothing`` is rho
        (s), the weight of the objective's control-variation term (docs/model.md
        section 5; 0: the objective is T)."""
        raise NotImplementedError

    @staticmethod
    def available() -> bool:
        return True


# --------------------------------------------------------------------------- minimize
class EvaluationError(Exception):
    """Raised by a problem callback at a point where the functions are not defined:
    Ipopt is told the evaluation failed (it then shortens the step)."""


@dataclass
class IpoptOutcome:
    """What :func:`minimize` returns.

    Attributes
    ----------
    x : ndarray, shape (n,)
    g : ndarray, shape (m,)
        Constraint values at x.
    mult_g : ndarray, shape (m,)
        Constraint multipliers (Ipopt's sign: L = f + mult_g^T g).
    mult_x_L, mult_x_U : ndarray, shape (n,)
        Bound multipliers (non-negative).
    objective : float
    ipopt_status : str
    status : str
        auvplan's status (:data:`STATUS`).
    """

    x: np.ndarray
    g: np.ndarray
    mult_g: np.ndarray
    mult_x_L: np.ndarray
    mult_x_U: np.ndarray
    objective: float
    ipopt_status: str
    status: str

    @property
    def converged(self) -> bool:
        return self.status in CONVERGED


def minimize(problem, x0, lb, ub, cl, cu, options: dict, mult_g=None, mult_x_L=None,
             mult_x_U=None, x_scale=None) -> IpoptOutcome:
    """Solve ``min f(x)  s.t.  cl <= g(x) <= cu,  lb <= x <= ub`` with Ipopt.

    Parameters
    ----------
    problem : object
        With the ``cyipopt`` protocol: ``objective(x)``, ``gradient(x)``,
        ``constraints(x)``, ``jacobian(x)`` (values in the order of
        ``jacobianstructure() -> (rows, cols)``), optionally ``hessian(x, lam,
        obj_factor)`` and ``hessianstructure()`` (lower triangle) and
        ``intermediate(alg_mod, iter_count, obj_value, inf_pr, ...) -> bool``
        (False stops Ipopt). A callback raises :class:`EvaluationError` where the
        functions are undefined. SIGINT and SIGTERM are deferred during the solve
        (:func:`auvplan.interrupt.deferred`): a pending signal stops Ipopt at its next
        iteration, and :class:`~auvplan.interrupt.Interrupted` is raised when it has
        stopped.
    x0 : ndarray, shape (n,)
    lb, ub : ndarray, shape (n,)
        Bounds (inf for none).
    cl, cu : ndarray, shape (m,)
    options : dict
        Ipopt options, applied as given (see :func:`merge_options`).
    mult_g, mult_x_L, mult_x_U : ndarray, optional
        Multipliers of a warm start (read by Ipopt with ``warm_start_init_point``).
    x_scale : ndarray, shape (n,), optional
        Positive units of the variables: Ipopt iterates on w = x / x_scale
        (:class:`ScaledProblem`), so that variables of different units (seconds,
        newtons) are of order one for its steps, its bound handling and a
        quasi-Newton Hessian. Everything given and returned stays in x.

    Returns
    -------
    IpoptOutcome
    """
    if x_scale is not None:
        return _minimize_scaled(problem, x0, lb, ub, cl, cu, options, mult_g, mult_x_L,
                                mult_x_U, np.asarray(x_scale, float))
    lib = _library()
    with interrupt.deferred():  # raises Interrupted after Ipopt stopped, if signalled
        if lib is None:
            return _minimize_cyipopt(problem, x0, lb, ub, cl, cu, options, mult_g,
                                     mult_x_L, mult_x_U)
        return _CProblem(lib, problem, x0, lb, ub, cl, cu).solve(options, mult_g,
                                                                 mult_x_L, mult_x_U)


class ScaledProblem:
    """A problem of :func:`minimize`'s protocol in the variables w = x / s.

    With S = diag(s): f_w(w) = f(S w), grad_w = S grad_x, the Jacobian's column j times
    s_j and the Hessian's entry (i, j) times s_i s_j (same structures). ``hessian``,
    ``hessianstructure`` and ``intermediate`` exist where the wrapped problem has them.
    """

    def __init__(self, problem, scale):
        self.problem, self.s = problem, np.asarray(scale, float)
        rows, cols = problem.jacobianstructure()
        self._structure = (rows, cols)
        self._jac_scale = self.s[np.asarray(cols)]
        if hasattr(problem, "hessianstructure"):
            h_rows, h_cols = problem.hessianstructure()
            self._h_structure = (h_rows, h_cols)
            self._h_scale = self.s[np.asarray(h_rows)] * self.s[np.asarray(h_cols)]
            self.hessianstructure = lambda: self._h_structure
            self.hessian = lambda w, lam, obj_factor: np.asarray(
                problem.hessian(w * self.s, lam, obj_factor), float) * self._h_scale
        if hasattr(problem, "intermediate"):
            self.intermediate = problem.intermediate

    def objective(self, w):
        return self.problem.objective(w * self.s)

    def gradient(self, w):
        return np.asarray(self.problem.gradient(w * self.s), float) * self.s

    def constraints(self, w):
        return self.problem.constraints(w * self.s)

    def jacobianstructure(self):
        return self._structure

    def jacobian(self, w):
        return np.asarray(self.problem.jacobian(w * self.s), float) * self._jac_scale


def _minimize_scaled(problem, x0, lb, ub, cl, cu, options, mult_g, mult_x_L, mult_x_U, s):
    """:func:`minimize` on :class:`ScaledProblem`; x and the bound multipliers mapped
    back (a bound multiplier of w is s times the one of x)."""
    if s.shape != np.shape(x0) or not np.all(np.isfinite(s) & (s > 0)):
        raise ValueError("x_scale must be positive and finite, one per variable")
    scaled = lambda v: None if v is None else np.asarray(v, float) * s
    out = minimize(ScaledProblem(problem, s), np.asarray(x0, float) / s,
                   np.asarray(lb, float) / s, np.asarray(ub, float) / s, cl, cu, options,
                   mult_g, scaled(mult_x_L), scaled(mult_x_U))
    return replace(out, x=out.x * s, mult_x_L=out.mult_x_L / s, mult_x_U=out.mult_x_U / s)


def _minimize_cyipopt(problem, x0, lb, ub, cl, cu, options, mult_g, mult_x_L, mult_x_U):
    import cyipopt

    class _Adapter:  # EvaluationError -> cyipopt's own evaluation error
        def __getattr__(self, name):
            fn = getattr(problem, name)

            def call(*args):
                try:
                    return fn(*args)
                except EvaluationError as exc:
                    raise cyipopt.CyIpoptEvaluationError(str(exc)) from None

            def intermediate(*args):  # as in the C path: a pending signal stops Ipopt
                out = fn(*args)
                return not interrupt.pending() and (True if out is None else bool(out))
            return intermediate if name == "intermediate" else call

    nlp = cyipopt.Problem(n=len(x0), m=len(cl), problem_obj=_Adapter(), lb=lb, ub=ub,
                          cl=cl, cu=cu)
    for key, value in options.items():
        nlp.add_option(key, value)
    kw = {}
    if mult_g is not None:
        kw = {"lagrange": mult_g, "zl": mult_x_L, "zu": mult_x_U}
    x, info = nlp.solve(np.asarray(x0, float), **kw)
    ipopt_status, status = from_return_code(info["status"])
    return IpoptOutcome(x=np.asarray(x, float), g=np.asarray(info["g"], float),
                        mult_g=np.asarray(info["mult_g"], float),
                        mult_x_L=np.asarray(info["mult_x_L"], float),
                        mult_x_U=np.asarray(info["mult_x_U"], float),
                        objective=float(info["obj_val"]), ipopt_status=ipopt_status,
                        status=status)


# ------------------------------------------------------------- Ipopt's C interface
_D = ctypes.c_double
_I = ctypes.c_int
_B = ctypes.c_bool
_P = ctypes.c_void_p
_EVAL_F = ctypes.CFUNCTYPE(_B, _I, _P, _B, _P, _P)
_EVAL_GRAD_F = ctypes.CFUNCTYPE(_B, _I, _P, _B, _P, _P)
_EVAL_G = ctypes.CFUNCTYPE(_B, _I, _P, _B, _I, _P, _P)
_EVAL_JAC_G = ctypes.CFUNCTYPE(_B, _I, _P, _B, _I, _I, _P, _P, _P, _P)
_EVAL_H = ctypes.CFUNCTYPE(_B, _I, _P, _B, _D, _I, _P, _B, _I, _P, _P, _P, _P)
_INTERMEDIATE = ctypes.CFUNCTYPE(_B, _I, _I, _D, _D, _D, _D, _D, _D, _D, _D, _I, _P)
_LIB = []


def load() -> bool:
    """Load Ipopt in this process now (the C library, or cyipopt where it is not found).

    A process that forks workers calls it first: each worker then inherits the loaded
    library instead of loading it again (0.27 s per process measured here).

    Returns
    -------
    bool
        True where the C interface is used, False for cyipopt.
    """
    if _library() is not None:
        return True
    importlib.import_module("cyipopt")
    return False


def _library_path() -> str | None:
    """libipopt of the cyipopt-wheels distribution (``cyipopt_wheels.libs``), or the
    one beside cyipopt's extension module; None if neither is there."""
    if os.environ.get("AUVPLAN_IPOPT_LIBRARY"):
        return os.environ["AUVPLAN_IPOPT_LIBRARY"]
    spec = importlib.util.find_spec("cyipopt")
    if spec is None or not spec.origin:
        return None
    site = os.path.dirname(os.path.dirname(spec.origin))
    for pattern in ("cyipopt_wheels.libs/libipopt*.so*", "cyipopt*.libs/libipopt*.so*",
                    "cyipopt*.libs/libipopt*.dylib", "cyipopt/libipopt*.so*"):
        found = sorted(glob.glob(os.path.join(site, pattern)))
        if found:
            return found[0]
    return None


def _library():
    """The loaded Ipopt C library with its prototypes declared, or None."""
    if _LIB:
        return _LIB[0]
    lib = None
    path = _library_path()
    if path is not None and not os.environ.get("AUVPLAN_USE_CYIPOPT"):
        try:
            try:  # cyipopt's extension loads the library with its dependencies
                importlib.import_module("cyipopt")
            except ImportError:
                pass
            lib = ctypes.CDLL(path)
            lib.CreateIpoptProblem.restype = _P
            lib.CreateIpoptProblem.argtypes = [_I, _P, _P, _I, _P, _P, _I, _I, _I,
                                               _EVAL_F, _EVAL_G, _EVAL_GRAD_F,
                                               _EVAL_JAC_G, _EVAL_H]
            lib.FreeIpoptProblem.argtypes = [_P]
            lib.FreeIpoptProblem.restype = None
            for name, kind in (("AddIpoptStrOption", ctypes.c_char_p),
                               ("AddIpoptNumOption", _D), ("AddIpoptIntOption", _I)):
                fn = getattr(lib, name)
                fn.argtypes = [_P, ctypes.c_char_p, kind]
                fn.restype = _B
            lib.SetIntermediateCallback.argtypes = [_P, _INTERMEDIATE]
            lib.SetIntermediateCallback.restype = _B
            lib.IpoptSolve.argtypes = [_P, _P, _P, _P, _P, _P, _P, _P]
            lib.IpoptSolve.restype = _I
        except (OSError, AttributeError):
            lib = None
    _LIB.append(lib)
    return lib


def _view(address, n):
    """A float64 array of n entries over C memory (no copy)."""
    return np.frombuffer((_D * n).from_address(address), dtype=np.float64)


def _fill(address, values, n):
    values = np.ascontiguousarray(values, dtype=np.float64)
    if values.size != n:
        raise ValueError(f"a callback returned {values.size} values, Ipopt expects {n}")
    ctypes.memmove(address, values.ctypes.data, 8 * n)


def _fill_index(address, values, n):
    values = np.ascontiguousarray(values, dtype=np.intc)
    if values.size != n:
        raise ValueError(f"a structure has {values.size} entries, not {n}")
    ctypes.memmove(address, values.ctypes.data, values.itemsize * n)


class _CProblem:
    """One Ipopt problem of the C interface around a cyipopt-protocol object."""

    def __init__(self, lib, problem, x0, lb, ub, cl, cu):
        self.lib, self.p = lib, problem
        self.x0 = np.array(x0, dtype=np.float64)
        self.n, self.m = len(self.x0), len(cl)
        big = 1e20  # Ipopt's default nlp_*_bound_inf is 1e19
        self.lb = np.clip(np.asarray(lb, np.float64), -big, big)
        self.ub = np.clip(np.asarray(ub, np.float64), -big, big)
        self.cl = np.clip(np.asarray(cl, np.float64), -big, big)
        self.cu = np.clip(np.asarray(cu, np.float64), -big, big)
        self.jac_rows, self.jac_cols = (np.asarray(a) for a in problem.jacobianstructure())
        self.has_hessian = hasattr(problem, "hessianstructure")
        if self.has_hessian:
            self.hess_rows, self.hess_cols = (np.asarray(a)
                                              for a in problem.hessianstructure())
        else:
            self.hess_rows = self.hess_cols = np.zeros(0, dtype=int)
        self.error = None

    # every callback: EvaluationError -> False; any other exception is kept, Ipopt is
    # stopped, and the exception is raised again after IpoptSolve returns
    def _guard(self, fn):
        def call(*args):
            if self.error is not None:
                return False
            try:
                return fn(*args)
            except EvaluationError:
                return False
            except BaseException as exc:  # noqa: BLE001 (re-raised after the solve)
                self.error = exc
                return False
        return call

    def _callbacks(self):
        p, n, m = self.p, self.n, self.m

        def eval_f(_n, x, new_x, obj, _ud):
            _D.from_address(obj).value = float(p.objective(_view(x, n)))
            return True

        def eval_grad_f(_n, x, new_x, grad, _ud):
            _fill(grad, p.gradient(_view(x, n)), n)
            return True

        def eval_g(_n, x, new_x, _m, g, _ud):
            _fill(g, p.constraints(_view(x, n)), m)
            return True

        def eval_jac_g(_n, x, new_x, _m, nele, rows, cols, values, _ud):
            if values is None:
                _fill_index(rows, self.jac_rows, nele)
                _fill_index(cols, self.jac_cols, nele)
            else:
                _fill(values, p.jacobian(_view(x, n)), nele)
            return True

        def eval_h(_n, x, new_x, obj_factor, _m, lam, new_lam, nele, rows, cols, values,
                   _ud):
            if values is None:
                _fill_index(rows, self.hess_rows, nele)
                _fill_index(cols, self.hess_cols, nele)
            else:
                _fill(values, p.hessian(_view(x, n), _view(lam, m) if m else np.zeros(0),
                                        obj_factor), nele)
            return True

        def intermediate(alg_mod, iter_count, obj, inf_pr, inf_du, mu, d_norm, reg,
                         alpha_du, alpha_pr, ls_trials, _ud):
            if interrupt.pending():
                return False  # stops Ipopt (User_Requested_Stop)
            fn = getattr(p, "intermediate", None)
            if fn is None:
                return True
            out = fn(alg_mod, iter_count, obj, inf_pr, inf_du, mu, d_norm, reg, alpha_du,
                     alpha_pr, ls_trials)
            return True if out is None else bool(out)

        g = self._guard
        return (_EVAL_F(g(eval_f)), _EVAL_G(g(eval_g)), _EVAL_GRAD_F(g(eval_grad_f)),
                _EVAL_JAC_G(g(eval_jac_g)), _EVAL_H(g(eval_h)),
                _INTERMEDIATE(g(intermediate)))

    def solve(self, options, mult_g=None, mult_x_L=None, mult_x_U=None) -> IpoptOutcome:
        lib = self.lib
        f, gfun, grad, jac, hess, inter = self._callbacks()  # kept alive until the end
        handle = lib.CreateIpoptProblem(
            self.n, self.lb.ctypes.data, self.ub.ctypes.data, self.m,
            self.cl.ctypes.data, self.cu.ctypes.data, len(self.jac_rows),
            len(self.hess_rows), 0, f, gfun, grad, jac, hess)
        if not handle:
            raise ValueError("Ipopt refused the problem (sizes or bounds)")
        try:
            opts = dict(options)
            if not self.has_hessian:
                opts.setdefault("hessian_approximation", "limited-memory")
            for key, value in opts.items():
                _add_option(lib, handle, key, value)
            lib.SetIntermediateCallback(handle, inter)
            x = self.x0.copy()
            g = np.zeros(self.m)
            obj = _D(0.0)
            lam = np.zeros(self.m) if mult_g is None else np.array(mult_g, np.float64)
            zl = np.zeros(self.n) if mult_x_L is None else np.array(mult_x_L, np.float64)
            zu = np.zeros(self.n) if mult_x_U is None else np.array(mult_x_U, np.float64)
            code = lib.IpoptSolve(handle, x.ctypes.data, g.ctypes.data,
                                  ctypes.addressof(obj), lam.ctypes.data, zl.ctypes.data,
                                  zu.ctypes.data, None)
        finally:
            lib.FreeIpoptProblem(handle)
        if self.error is not None:
            raise self.error
        ipopt_status, status = from_return_code(code)
        return IpoptOutcome(x=x, g=g, mult_g=lam, mult_x_L=zl, mult_x_U=zu,
                            objective=float(obj.value), ipopt_status=ipopt_status,
                            status=status)


def _add_option(lib, handle, key, value):
    name = str(key).encode()
    if isinstance(value, bool):
        ok = lib.AddIpoptStrOption(handle, name, b"yes" if value else b"no")
    elif isinstance(value, (int, np.integer)):
        ok = lib.AddIpoptIntOption(handle, name, int(value))
    elif isinstance(value, (float, np.floating)):
        ok = lib.AddIpoptNumOption(handle, name, float(value))
    else:
        ok = lib.AddIpoptStrOption(handle, name, str(value).encode())
    if not ok:
        raise ValueError(f"Ipopt does not take option {key} = {value!r}")
