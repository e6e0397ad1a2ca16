"""Fast numeric evaluation of CasADi functions (the integrator's right-hand side, the
NLP's step derivatives).

DOP853 calls the right-hand side of the variational equations thousands of times per
shooting evaluation, and a CasADi ``Function`` call from Python costs ~50-70 us of
argument conversion for a few microseconds of arithmetic. :func:`fast_function`
generates C code for the function (CasADi's code generator), compiles it once with
the system C compiler into a shared library cached under ``~/.cache/auvplan`` (keyed
by a hash of the code), and calls it through ctypes with preallocated buffers (~2 us).
:func:`grid_function` does the same for a function evaluated at every interval of a
grid: one C call loops over the N columns and writes into a caller's array.
Without a compiler (or with ``AUVPLAN_NO_CODEGEN=1``) both fall back to CasADi calls:
the same numbers, only slower.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

_LIBS = {}


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "auvplan" / "kernels"


def _compiler():
    if os.environ.get("AUVPLAN_NO_CODEGEN"):
        return None
    for cc in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


def _build(fn, extra: str = "") -> Path | None:
    """Compile ``fn`` (and the C text ``extra`` appended to its code) to a shared
    library; None if that is not possible here."""
    cc = _compiler()
    if cc is None:
        return None
    with tempfile.TemporaryDirectory(prefix="auvplan-cg-") as tmp:
        name = f"{fn.name()}.c"
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            fn.generate(name, {"with_header": False})
        finally:
            os.chdir(cwd)
        source = (Path(tmp) / name).read_text() + extra
        (Path(tmp) / name).write_text(source)
        digest = hashlib.sha256(source.encode()).hexdigest()[:24]
        lib = _cache_dir() / f"{fn.name()}_{digest}.so"
        if lib.exists():
            return lib
        lib.parent.mkdir(parents=True, exist_ok=True)
        part = lib.with_suffix(f".{os.getpid()}.tmp")
        try:
            subprocess.run([cc, "-O2", "-fPIC", "-shared", "-o", str(part),
                            str(Path(tmp) / name), "-lm"], check=True,
                           capture_output=True, timeout=120)
            os.replace(part, lib)
        except (OSError, subprocess.SubprocessError):
            if part.exists():
                part.unlink()
            return None
    return lib


def _library(key, fn, extra: str = "") -> Path | None:
    """The shared library of ``fn`` (:func:`_build`), built once per process and key;
    None where it cannot be built."""
    if key not in _LIBS:
        try:
            _LIBS[key] = _build(fn, extra)
        except Exception:  # code generation is an optimisation, never a failure
            _LIBS[key] = None
    return _LIBS[key]


class _CompiledFunction:
    """ctypes caller of a CasADi-generated function with dense vector inputs/outputs."""

    def __init__(self, fn, lib_path):
        lib = ctypes.CDLL(str(lib_path))
        name = fn.name()
        self._f = getattr(lib, name)
        self._f.restype = ctypes.c_int
        work = getattr(lib, f"{name}_work")
        sz = [ctypes.c_longlong() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sz])
        n_arg, n_res, n_iw, n_w = (max(int(s.value), 1) for s in sz)
        self._iw = np.zeros(n_iw, dtype=np.int64)
        self._w = np.zeros(n_w)
        self._args = (ctypes.c_void_p * n_arg)()
        self._res = (ctypes.c_void_p * n_res)()
        if any(fn.nnz_out(i) != fn.numel_out(i) for i in range(fn.n_out())):
            raise ValueError("outputs must be dense (casadi.densify)")
        self._out = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, o in enumerate(self._out):
            self._res[i] = o.ctypes.data
        self._iw_p = ctypes.c_void_p(self._iw.ctypes.data)
        self._w_p = ctypes.c_void_p(self._w.ctypes.data)
        # inputs are copied into fixed buffers, so the pointers are set once
        self._in = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        for i, buf in enumerate(self._in):
            self._args[i] = buf.ctypes.data
        self._call = lambda: self._f(self._args, self._res, self._iw_p, self._w_p, 0)

    def __call__(self, *args):
        for buf, a in zip(self._in, args):
            buf[:] = a
        if self._call():
            raise ArithmeticError("evaluation failed")
        return self._out[0].copy()

    def bind(self, *fixed):
        """``fun(t, y)`` = ``self(y, *fixed)``, an ODE right-hand side: the fixed inputs
        are copied once into buffers of its own (two bound callers never share them)."""
        args = (ctypes.c_void_p * len(self._args))()
        y_buf = np.zeros_like(self._in[0])
        own = [y_buf] + [np.array(a, float).ravel() for a in fixed]
        for i, buf in enumerate(own):
            args[i] = buf.ctypes.data
        f, res, iw, w, out = self._f, self._res, self._iw_p, self._w_p, self._out[0]

        def fun(t, y):
            y_buf[:] = y
            if f(args, res, iw, w, 0):
                raise ArithmeticError("evaluation failed")
            return out.copy()

        fun.buffers = own  # keeps them alive with the caller
        return fun


class _Fallback:
    def __init__(self, fn):
        self.fn = fn

    def __call__(self, *args):
        return self.fn(*args).full().ravel()

    def bind(self, *fixed):
        """``fun(t, y)`` = ``self(y, *fixed)`` (see :meth:`_CompiledFunction.bind`)."""
        return lambda t, y: self(y, *fixed)


def fast_function(fn):
    """A numeric caller of a CasADi ``Function`` with one dense output.

    Returns
    -------
    callable
        ``call(*inputs) -> ndarray`` (the first output, flattened column-major).
    """
    lib = _library(fn.serialize() if hasattr(fn, "serialize") else id(fn), fn)
    if lib is not None:
        try:
            return _CompiledFunction(fn, lib)
        except (OSError, ValueError):
            pass
    return _Fallback(fn)


# ----------------------------------------------------------------------- grid loops
_LOOP = """
int {name}_grid(const casadi_real* a0, const casadi_real* a1, casadi_real* out,
                casadi_int n, casadi_int s0, casadi_int s1, casadi_int so,
                casadi_int* iw, casadi_real* w) {{
  const casadi_real* arg[{n_arg}];
  casadi_real* res[{n_res}];
  casadi_int k;
  for (k = 0; k < n; ++k) {{
    arg[0] = a0 + k * s0;
    arg[1] = a1 ? a1 + k * s1 : 0;
    res[0] = out + k * so;
    if ({name}(arg, res, iw, w, 0)) return 1;
  }}
  return 0;
}}
"""


def _work_sizes(fn):
    return [int(fn.sz_arg()), int(fn.sz_res()), max(int(fn.sz_iw()), 1),
            max(int(fn.sz_w()), 1)]


class _GridCompiled:
    """ctypes caller of ``<name>_grid``: one C loop over the columns of a grid."""

    def __init__(self, fn, lib_path):
        lib = ctypes.CDLL(str(lib_path))
        self._f = getattr(lib, f"{fn.name()}_grid")
        self._f.restype = ctypes.c_int
        dp, ip = ctypes.c_void_p, ctypes.c_longlong
        self._f.argtypes = [dp, dp, dp, ip, ip, ip, ip, dp, dp]
        _, _, n_iw, n_w = _work_sizes(fn)
        self._iw = np.zeros(n_iw, dtype=np.int64)
        self._w = np.zeros(n_w)
        self.sizes = [fn.nnz_in(i) for i in range(fn.n_in())]
        self.size_out = fn.nnz_out(0)

    def __call__(self, out, *args):
        n = out.shape[0]
        a0 = args[0]
        a1 = args[1] if len(args) > 1 else None
        if self._f(a0.ctypes.data, None if a1 is None else a1.ctypes.data,
                   out.ctypes.data, n, self.sizes[0],
                   self.sizes[1] if a1 is not None else 0, self.size_out,
                   self._iw.ctypes.data, self._w.ctypes.data):
            raise ArithmeticError("evaluation failed")
        return out


class _GridFallback:
    """The same loop through CasADi's ``Function.map`` (no compiler here)."""

    def __init__(self, fn):
        self.fn, self.maps = fn, {}

    def __call__(self, out, *args):
        n = out.shape[0]
        if n not in self.maps:
            self.maps[n] = self.fn.map(n, "thread", 2)
        res = self.maps[n](*[a.T for a in args])  # columns are the grid intervals
        out[:] = res.full().T
        return out


def grid_function(fn):
    """A caller of a CasADi ``Function`` of one or two dense inputs and one dense output,
    evaluated at every interval of a grid.

    Returns
    -------
    callable
        ``call(out, a0[, a1]) -> out``: ``a0`` of shape (n, nnz_in(0)) and ``a1`` of
        shape (n, nnz_in(1)), C-contiguous float arrays (row k is interval k); writes
        row k of ``out`` (n, nnz_out(0)) with ``fn(a0[k], a1[k])``.
    """
    if fn.n_in() > 2 or fn.n_out() != 1:
        raise ValueError("grid functions take one or two inputs and give one output")
    n_arg, n_res, _, _ = _work_sizes(fn)
    extra = _LOOP.format(name=fn.name(), n_arg=max(n_arg, 2), n_res=max(n_res, 1))
    lib = _library(("grid", fn.serialize()), fn, extra)
    if lib is not None:
        try:
            return _GridCompiled(fn, lib)
        except (OSError, AttributeError):
            pass
    return _GridFallback(fn)
