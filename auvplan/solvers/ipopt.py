"""The solver layer: one way to call Ipopt, its statuses, its options and its report.

Every NLP backend (:mod:`auvplan.methods.nlp.backends`, :mod:`auvplan.methods.nlp.mapped`) and STPP
(:mod:`auvplan.methods.stpp.method`) go through this module:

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
through its C interface (:mod:`auvplan.solvers.ipopt_c`). Where that library is not found,
it uses ``cyipopt.Problem``: the same Ipopt, the same numbers, slower.
This module does not import Pyomo.
"""
from __future__ import annotations

import ctypes
import importlib
from dataclasses import dataclass, field, replace

import numpy as np

from auvplan.numerics import interrupt
from auvplan.solvers import ipopt_c
from auvplan.solvers.ipopt_c import EvaluationError, Solution
from auvplan.solvers.status import CONVERGED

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


#: Options of a cold start that is a flown plan (feasible, its thrust on the bounds
#: along bang arcs; docs/methods.md, "Cold starts"): a small initial barrier, so that
#: Ipopt does not first push the thrust off its bounds (with Ipopt's defaults,
#: mu_init 0.1 and bound_push 1e-2, plans of the 180-degree turn wandered off to the
#: iteration cap; tests/test_suite.py).
FEASIBLE_START_OPTIONS = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}


def merge_options(user: dict, warm_start: bool = False, defaults: dict | None = None,
                  drop: tuple = (), feasible: bool = False) -> dict:
    """The options of one solve: ``defaults`` (:data:`DEFAULT_OPTIONS`), then
    :data:`WARM_START_OPTIONS` for a warm start (or :data:`FEASIBLE_START_OPTIONS` for
    a ``feasible`` cold start), then ``user``; keys in ``drop`` removed (e.g. ``sb``,
    which the executable does not take).
    """
    opts = dict(DEFAULT_OPTIONS if defaults is None else defaults)
    if warm_start:
        opts.update(WARM_START_OPTIONS)
    elif feasible:
        opts.update(FEASIBLE_START_OPTIONS)
    opts.update(user)
    for key in drop:
        opts.pop(key, None)
    return opts


def violation(g, cl, cu, x=None, lb=None, ub=None) -> float:
    """Largest violation of ``cl <= g <= cu`` (and of ``lb <= x <= ub`` if given);
    inf if g holds a NaN or inf.
    """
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
        """The status is ``optimal`` or ``acceptable``."""
        return self.status in CONVERGED


# --------------------------------------------------------------------------- minimize
@dataclass
class IpoptOutcome:
    """What :func:`minimize` returns: Ipopt's final point and how it ended.

    Attributes
    ----------
    point : Solution
        x (n,), the constraint values g (m,), the constraint multipliers mult_g (m,;
        Ipopt's sign: L = f + mult_g^T g), the bound multipliers mult_x_L and mult_x_U
        (n,; non-negative), the objective and Ipopt's return code
        (:class:`auvplan.solvers.ipopt_c.Solution`); each is also an attribute of the outcome.
    ipopt_status : str
    status : str
        auvplan's status (:data:`STATUS`).
    """

    point: Solution
    ipopt_status: str
    status: str

    @classmethod
    def of(cls, point: Solution) -> "IpoptOutcome":
        """The outcome of a point, its statuses read from its return code."""
        ipopt_status, status = from_return_code(point.code)
        return cls(point, ipopt_status, status)

    def __getattr__(self, name):  # x, g, mult_g, mult_x_L, mult_x_U, objective
        if name in Solution._fields:
            return getattr(self.point, name)
        raise AttributeError(name)

    @property
    def converged(self) -> bool:
        """The status is ``optimal`` or ``acceptable``."""
        return self.status in CONVERGED


#: Bytes of freed memory that glibc keeps at the top of the heap (``M_TOP_PAD``) in a
#: process that uses Ipopt: MUMPS allocates its workspace for every factorisation and
#: frees it after, glibc returned the heap's top to the kernel each time, and the next
#: factorisation page-faulted it back, zeroed (584 000 page faults in one cold start of
#: the 180-degree turn at N = 370; docs/performance.md, "Memory kept between
#: factorisations"). None: glibc's default (128 kB).
HEAP_TOP_PAD = 256 * 2**20
_HEAP: list[bool] = []


def keep_heap_top() -> bool:
    """Set glibc's ``M_TOP_PAD`` to :data:`HEAP_TOP_PAD`, once per process (forked
    workers inherit it); False where there is no glibc ``mallopt`` or it is not set.
    Only how much freed memory stays with the process changes, not a result.
    """
    if not _HEAP:
        done = False
        if HEAP_TOP_PAD is not None:
            try:
                mallopt = ctypes.CDLL(None).mallopt
                mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
                done = bool(mallopt(-2, int(HEAP_TOP_PAD)))   # -2: M_TOP_PAD (malloc.h)
            except (AttributeError, OSError):
                done = False
        _HEAP.append(done)
    return _HEAP[0]


@dataclass(frozen=True)
class Bounds:
    """The bounds of ``min f(x)  s.t.  cl <= g(x) <= cu,  lb <= x <= ub`` (inf: none)."""

    lb: np.ndarray      # (n,)
    ub: np.ndarray      # (n,)
    cl: np.ndarray      # (m,)
    cu: np.ndarray      # (m,)

    def scaled(self, s: np.ndarray) -> Bounds:
        """The bounds of w = x / s."""
        return Bounds(np.asarray(self.lb, float) / s, np.asarray(self.ub, float) / s,
                      self.cl, self.cu)


@dataclass(frozen=True)
class Multipliers:
    """A warm start's multipliers: of the constraints (m,; Ipopt's sign,
    L = f + g^T mult_g) and of the lower and upper bounds (n,; non-negative).
    """

    g: np.ndarray
    x_L: np.ndarray
    x_U: np.ndarray

    @classmethod
    def of(cls, outcome: IpoptOutcome) -> Multipliers:
        """The multipliers where a solve stopped."""
        return cls(outcome.mult_g, outcome.mult_x_L, outcome.mult_x_U)


def minimize(problem, x0, bounds: Bounds, options: dict, warm: Multipliers | None = None,
             x_scale=None) -> IpoptOutcome:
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
        (:func:`auvplan.numerics.interrupt.deferred`): a pending signal stops Ipopt at its next
        iteration, and :class:`~auvplan.numerics.interrupt.Interrupted` is raised when it has
        stopped.
    x0 : ndarray, shape (n,)
    bounds : Bounds
        lb, ub (n,) and cl, cu (m,); inf for none.
    options : dict
        Ipopt options, applied as given (see :func:`merge_options`).
    warm : Multipliers, optional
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
        return _minimize_scaled(problem, x0, bounds, options, warm,
                                np.asarray(x_scale, float))
    lib = ipopt_c.library()
    keep_heap_top()
    with interrupt.deferred():  # raises Interrupted after Ipopt stopped, if signalled
        if lib is None:
            return _minimize_cyipopt(problem, x0, bounds, options, warm)
        sol = ipopt_c.CProblem(lib, problem, x0, bounds).solve(options, warm)
    return IpoptOutcome.of(sol)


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
        """f at the unscaled point."""
        return self.problem.objective(w * self.s)

    def gradient(self, w):
        """The gradient in the scaled variables."""
        return np.asarray(self.problem.gradient(w * self.s), float) * self.s

    def constraints(self, w):
        """g at the unscaled point."""
        return self.problem.constraints(w * self.s)

    def jacobianstructure(self):
        """The Jacobian's pattern (the problem's)."""
        return self._structure

    def jacobian(self, w):
        """The Jacobian's values in the scaled variables."""
        return np.asarray(self.problem.jacobian(w * self.s), float) * self._jac_scale


def _minimize_scaled(problem, x0, bounds: Bounds, options: dict, warm: Multipliers | None,
                     s: np.ndarray) -> IpoptOutcome:
    """:func:`minimize` on :class:`ScaledProblem`; x and the bound multipliers mapped
    back (a bound multiplier of w is s times the one of x).
    """
    if s.shape != np.shape(x0) or not np.all(np.isfinite(s) & (s > 0)):
        raise ValueError("x_scale must be positive and finite, one per variable")
    if warm is not None:
        warm = Multipliers(warm.g, np.asarray(warm.x_L, float) * s,
                           np.asarray(warm.x_U, float) * s)
    out = minimize(ScaledProblem(problem, s), np.asarray(x0, float) / s, bounds.scaled(s),
                   options, warm)
    return replace(out, point=out.point._replace(x=out.x * s, mult_x_L=out.mult_x_L / s,
                                                 mult_x_U=out.mult_x_U / s))


def _minimize_cyipopt(problem, x0, bounds: Bounds, options: dict,
                      warm: Multipliers | None = None) -> IpoptOutcome:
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

    nlp = cyipopt.Problem(n=len(x0), m=len(bounds.cl), problem_obj=_Adapter(),
                          lb=bounds.lb, ub=bounds.ub, cl=bounds.cl, cu=bounds.cu)
    for key, value in options.items():
        nlp.add_option(key, value)
    kw = {}
    if warm is not None:
        kw = {"lagrange": warm.g, "zl": warm.x_L, "zu": warm.x_U}
    x, info = nlp.solve(np.asarray(x0, float), **kw)
    return IpoptOutcome.of(Solution(
        x=np.asarray(x, float), g=np.asarray(info["g"], float),
        mult_g=np.asarray(info["mult_g"], float),
        mult_x_L=np.asarray(info["mult_x_L"], float),
        mult_x_U=np.asarray(info["mult_x_U"], float), objective=float(info["obj_val"]),
        code=int(info["status"])))


def load() -> bool:
    """Load Ipopt in this process now (the C library, or cyipopt where it is not found).

    A process that forks workers calls it first: each worker then inherits the loaded
    library instead of loading it again.

    Returns
    -------
    bool
        True where the C interface is used, False for cyipopt.
    """
    keep_heap_top()
    if ipopt_c.library() is not None:
        return True
    importlib.import_module("cyipopt")
    return False
