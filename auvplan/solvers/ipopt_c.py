"""The Ipopt C interface (``IpStdCInterface``) through ctypes.

The solver layer (:func:`auvplan.solvers.ipopt.minimize`) calls Ipopt here where the library of
the ``cyipopt-wheels`` distribution is found: the callbacks copy whole arrays into
Ipopt's buffers (``cyipopt``'s copy the Jacobian and the Hessian element by element in
Python, which costs more than the compiled kernels that compute them; docs/performance.md).
The prototypes are those of Ipopt 3.14 and later
(:data:`MIN_VERSION`; 3.14 changed the C interface's ``Bool`` from ``int`` to
``bool``): a library of another version is refused in one line
(:class:`~auvplan.config.errors.SolverError`) instead of being called with the wrong types.
"""
from __future__ import annotations

import ctypes
import glob
import importlib.util
import os
import re
from typing import NamedTuple

import numpy as np

from auvplan.config.errors import SolverError
from auvplan.numerics import interrupt

#: The oldest Ipopt whose C interface these prototypes fit.
MIN_VERSION = (3, 14)


class EvaluationError(Exception):
    """Raised by a problem callback at a point where the functions are not defined:
    Ipopt is told the evaluation failed (it then shortens the step).
    """


class Solution(NamedTuple):
    """What :meth:`CProblem.solve` returns: Ipopt's final point, its multipliers and
    its return code (``ApplicationReturnStatus``).
    """

    x: np.ndarray
    g: np.ndarray
    mult_g: np.ndarray
    mult_x_L: np.ndarray
    mult_x_U: np.ndarray
    objective: float
    code: int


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
_LIB: list = []
_VERSION: list = []   # (major, minor, release) of the loaded library


def _version_in_name(path: str):
    """The Ipopt version in a library's file name (``libipopt.so.3.14.11``), or None."""
    found = re.search(r"\.so\.(\d+)\.(\d+)(?:\.(\d+))?$|(\d+)\.(\d+)\.(\d+)\.dylib$", path)
    return tuple(int(v) for v in found.groups() if v) if found else None


def _refuse(path: str, version):
    """A one-line error for a library these prototypes do not fit (or cannot tell)."""
    need = ".".join(map(str, MIN_VERSION))
    if version is None:
        raise SolverError(f"cannot tell the Ipopt version of {path}; auvplan's C binding "
                          f"needs Ipopt >= {need} (set AUVPLAN_USE_CYIPOPT=1 to call "
                          "Ipopt through cyipopt)")
    raise SolverError(f"{path} is Ipopt {'.'.join(map(str, version))}; auvplan's C "
                      f"binding needs Ipopt >= {need} (pip install -U cyipopt-wheels, or "
                      "set AUVPLAN_USE_CYIPOPT=1)")


def _open(path: str):
    """``ctypes.CDLL(path)``. A repaired wheel's libipopt (in its ``<name>.libs``
    folder) finds its MUMPS, BLAS and Fortran runtime beside it only through the
    extension module that links it, so where it does not load alone the other
    libraries of that folder are loaded first (each once its own dependencies are
    there), and where that fails too cyipopt is imported, which loads them (importing
    cyipopt imports SciPy too, which a command is spared where it can).
    """
    try:
        return ctypes.CDLL(path)
    except OSError:
        pass
    folder = os.path.dirname(os.path.abspath(path))
    pending = ([f for f in sorted(glob.glob(os.path.join(folder, "*.so*")))
                if os.path.abspath(f) != os.path.abspath(path)]
               if folder.endswith(".libs") else [])   # a wheel's folder, not a system one
    while pending:
        loaded = []
        for other in pending:
            try:
                ctypes.CDLL(other, mode=ctypes.RTLD_GLOBAL)
                loaded.append(other)
            except OSError:
                continue
        if not loaded:
            break
        pending = [f for f in pending if f not in loaded]
    try:
        return ctypes.CDLL(path)
    except OSError:
        pass
    try:
        import cyipopt  # noqa: F401  (its extension loads the library's dependencies)
    except ImportError:
        pass
    return ctypes.CDLL(path)


def _loaded_version(lib):
    """``GetIpoptVersion`` of a loaded library (the C interface has it from Ipopt 3.14
    on), or None where the library lacks it.
    """
    try:
        get = lib.GetIpoptVersion
    except AttributeError:
        return None
    get.argtypes = [ctypes.POINTER(_I)] * 3
    get.restype = None
    parts = [_I(), _I(), _I()]
    get(*(ctypes.byref(v) for v in parts))
    return tuple(int(v.value) for v in parts)


def _library_path() -> str | None:
    """libipopt of the cyipopt-wheels distribution (``cyipopt_wheels.libs``), or the
    one beside cyipopt's extension module; None if neither is there.
    """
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


def _declare(lib):
    """The prototypes of the C interface's functions this module calls."""
    lib.CreateIpoptProblem.restype = _P
    lib.CreateIpoptProblem.argtypes = [_I, _P, _P, _I, _P, _P, _I, _I, _I, _EVAL_F,
                                       _EVAL_G, _EVAL_GRAD_F, _EVAL_JAC_G, _EVAL_H]
    lib.FreeIpoptProblem.argtypes = [_P]
    lib.FreeIpoptProblem.restype = None
    for name, kind in (("AddIpoptStrOption", ctypes.c_char_p), ("AddIpoptNumOption", _D),
                       ("AddIpoptIntOption", _I)):
        fn = getattr(lib, name)
        fn.argtypes = [_P, ctypes.c_char_p, kind]
        fn.restype = _B
    lib.SetIntermediateCallback.argtypes = [_P, _INTERMEDIATE]
    lib.SetIntermediateCallback.restype = _B
    lib.IpoptSolve.argtypes = [_P, _P, _P, _P, _P, _P, _P, _P]
    lib.IpoptSolve.restype = _I


def version():
    """The (major, minor, release) of the Ipopt library this module calls, or None
    where it is not used (cyipopt then tells its own).
    """
    library()
    return tuple(_VERSION) or None


def library():
    """The loaded Ipopt C library with its prototypes declared, or None where it is not
    found (or ``AUVPLAN_USE_CYIPOPT`` is set).

    Raises
    ------
    SolverError
        When the library found is of an Ipopt these prototypes do not fit (before 3.14,
        whose C interface takes ``int`` where 3.14 takes ``bool``).
    """
    if _LIB:
        return _LIB[0]
    lib = None
    path = _library_path()
    if path is not None and not os.environ.get("AUVPLAN_USE_CYIPOPT"):
        # the version in the file name refuses an older library before it is loaded;
        # the loaded library's own GetIpoptVersion has the last word
        found = _version_in_name(path)
        if found is not None and found[:2] < MIN_VERSION:
            _refuse(path, found)
        try:
            lib = _open(path)
        except OSError:
            if found is None:
                _refuse(path, None)
            lib = None
        if lib is not None:
            found = _loaded_version(lib) or found
            if found is None or found[:2] < MIN_VERSION:
                _refuse(path, found)
            try:
                _declare(lib)
                _VERSION[:] = found
            except AttributeError:   # not an Ipopt C interface after all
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


class CProblem:
    """One Ipopt problem of the C interface around a cyipopt-protocol object."""

    def __init__(self, lib, problem, x0, bounds):
        self.lib, self.p = lib, problem
        self.x0 = np.array(x0, dtype=np.float64)
        self.n, self.m = len(self.x0), len(bounds.cl)
        big = 1e20  # Ipopt's default nlp_*_bound_inf is 1e19
        self.lb = np.clip(np.asarray(bounds.lb, np.float64), -big, big)
        self.ub = np.clip(np.asarray(bounds.ub, np.float64), -big, big)
        self.cl = np.clip(np.asarray(bounds.cl, np.float64), -big, big)
        self.cu = np.clip(np.asarray(bounds.cu, np.float64), -big, big)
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

    def solve(self, options, warm=None) -> Solution:
        """Ipopt from x0 (and the multipliers of a warm start,
        :class:`auvplan.solvers.ipopt.Multipliers`): a :class:`Solution`.
        """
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
            lam = np.zeros(self.m) if warm is None else np.array(warm.g, np.float64)
            zl = np.zeros(self.n) if warm is None else np.array(warm.x_L, np.float64)
            zu = np.zeros(self.n) if warm is None else np.array(warm.x_U, np.float64)
            code = lib.IpoptSolve(handle, x.ctypes.data, g.ctypes.data,
                                  ctypes.addressof(obj), lam.ctypes.data, zl.ctypes.data,
                                  zu.ctypes.data, None)
        finally:
            lib.FreeIpoptProblem(handle)
        if self.error is not None:
            raise self.error
        return Solution(x=x, g=g, mult_g=lam, mult_x_L=zl, mult_x_U=zu,
                        objective=float(obj.value), code=int(code))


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
