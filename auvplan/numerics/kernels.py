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
:func:`dop853_function` goes one step further for an ODE y' = g(y, p, t): SciPy's
DOP853 (its tableau, initial step, step-size control, error norm and dense output) runs
in C (``dop853.c``) around the generated right-hand side, so an integration is one
ctypes call instead of a Python loop of numpy operations per step (about 65 us of
overhead per step against 13 right-hand sides of ~2 us; docs/performance.md).
Without a compiler (or with ``AUVPLAN_NO_CODEGEN=1``) all fall back to CasADi calls
and SciPy's own ``DOP853``: the same method, only slower.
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

from auvplan.numerics.watcher import compile_watched as _compile

_LIBS: dict = {}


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


#: Generated sources longer than this (characters) are compiled with ``-O1``, shorter
#: ones with ``-O2``. CasADi writes a function as one straight-line C function, and
#: GCC's register allocation grows faster than linearly with its length, and on such
#: long functions ``-O1`` compiles much faster than ``-O2`` for kernels that run as
#: fast (docs/performance.md, "Compiled kernels").
LARGE_SOURCE = 250_000
#: Seconds a compilation may take before the CasADi fallback is used instead.
COMPILE_TIMEOUT = 900

def _build_tag(cc: str, opt: str) -> str:
    """What a library depends on besides its source: the compiler and its flags, and
    the versions of auvplan and CasADi (a library of another version is another file,
    never loaded by this one).
    """
    import casadi

    from auvplan import __version__

    return f"auvplan {__version__}; casadi {casadi.__version__}; {cc} {opt} -fPIC -shared"


#: The stamp appended to every library file (after its ELF image, where the loader does
#: not look), read back before the file is loaded: a truncated file, or one at the
#: right name that is not the library of this source (a copy, another build's
#: leftover), is rebuilt, never loaded.
_STAMP = b"\nauvplan-kernel %s\n"


def _stamp(digest: str) -> bytes:
    return _STAMP % digest.encode()


def _open(lib: Path, digest: str):
    """The library at ``lib`` if its file ends with the stamp of ``digest`` and loads;
    else None (a missing, truncated or foreign file). The stamp is read from the file
    before it is mapped: loading a truncated library could crash the process.
    """
    stamp = _stamp(digest)
    try:
        with open(lib, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() < len(stamp):
                return None
            fh.seek(-len(stamp), os.SEEK_END)
            if fh.read() != stamp:
                return None
    except OSError:
        return None
    try:
        return ctypes.CDLL(str(lib))
    except OSError:
        return None


_NOTICES: set = set()


def _notice(kind: str, message: str) -> None:
    """Say ``message`` on stderr, once per process and ``kind``."""
    if kind not in _NOTICES:
        _NOTICES.add(kind)
        import sys

        print(f"auvplan: {message}", file=sys.stderr)


def _writable(folder: Path) -> str | None:
    """None if files can be created in ``folder`` (made if missing), else why not."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            pass
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def _build(fn, extra: str = ""):
    """Compile ``fn`` (and the C text ``extra`` appended to its code) to a shared
    library in the cache, or take the one there, and load it; None if that is not
    possible here.

    The file's name holds the digest of the source and of :func:`_build_tag`; the
    library is written under a name of this process and renamed into place (two
    processes compiling the same kernel leave one good library), and checked by its
    stamp before use (:func:`_open`). Where the cache cannot be written the library is
    compiled into a folder of this process's, loaded, and removed (said once on
    stderr).
    """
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
        opt = "-O1" if len(source) > LARGE_SOURCE else "-O2"
        digest = hashlib.sha256((source + _build_tag(cc, opt)).encode()).hexdigest()[:24]
        (Path(tmp) / name).write_text(source)
        folder, own = _cache_dir(), None
        why = _writable(folder)
        if why is not None:
            _notice("cache", f"the kernel cache {folder} cannot be written ({why}): "
                    "compiling for this run only")
            # beside the source's folder, which the compiler's watcher removes
            folder = own = Path(tempfile.mkdtemp(prefix="auvplan-kernels-"))
        lib = folder / f"{fn.name()}_{digest}.so"
        try:
            handle = _open(lib, digest)
            if handle is not None:
                return handle
            part = lib.with_suffix(f".{os.getpid()}.tmp")
            try:
                _compile([cc, opt, "-fPIC", "-shared", "-o", str(part),
                          str(Path(tmp) / name), "-lm"], Path(tmp), part, lib,
                         COMPILE_TIMEOUT, trailer=_stamp(digest))
            except (OSError, subprocess.SubprocessError) as exc:
                part.unlink(missing_ok=True)
                why = (f"no result within {COMPILE_TIMEOUT} s"
                       if isinstance(exc, subprocess.TimeoutExpired)
                       else f"{cc} exited with {exc.returncode}"
                       if isinstance(exc, subprocess.CalledProcessError)
                       else f"{cc}: {exc.strerror or exc}")
                _notice("compile", f"a kernel could not be compiled ({fn.name()}: {why}): "
                        "CasADi evaluates the kernels that cannot, with the same numbers, "
                        "more slowly")
                return None
            return _open(lib, digest)
        finally:
            if own is not None:   # a loaded library stays mapped once its file goes
                shutil.rmtree(own, ignore_errors=True)


def _library(key, fn, extra: str = ""):
    """The loaded library of ``fn`` (:func:`_build`), built once per process and key;
    None where it cannot be built.
    """
    if key not in _LIBS:
        try:
            _LIBS[key] = _build(fn, extra)
        except Exception:  # code generation is an optimisation, never a failure
            _LIBS[key] = None
    return _LIBS[key]


def _parameters(fn, parameters, tail_of: int | None = None) -> np.ndarray | None:
    """The numbers bound to ``fn`` (None: nothing is bound), checked against their
    place: ``fn``'s last input, or with ``tail_of`` the end of that input (an ODE
    function's p, whose first entries the caller gives).
    """
    if parameters is None:
        return None
    theta = np.ascontiguousarray(parameters, float).ravel()
    room = fn.nnz_in(fn.n_in() - 1 if tail_of is None else tail_of)
    if theta.size > room or (tail_of is None and theta.size != room):
        raise ValueError(f"{fn.name()}: {theta.size} parameters for an input of {room}")
    return theta


class _CompiledFunction:
    """ctypes caller of a CasADi-generated function with dense vector inputs/outputs;
    with ``parameters`` its last input holds them, and the caller gives the others.
    """

    def __init__(self, fn, lib, parameters=None):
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
        theta = _parameters(fn, parameters)
        if theta is not None:   # copied once: the same for every call
            self._in[-1][:] = theta
        self._call = lambda: self._f(self._args, self._res, self._iw_p, self._w_p, 0)

    def __call__(self, *args):
        for buf, a in zip(self._in, args):
            buf[:] = a
        if self._call():
            raise ArithmeticError("evaluation failed")
        return self._out[0].copy()


class _Fallback:
    def __init__(self, fn, parameters=None):
        self.fn = fn
        theta = _parameters(fn, parameters)
        self._bound = () if theta is None else (theta,)

    def __call__(self, *args):
        return self.fn(*args, *self._bound).full().ravel()


def fast_function(fn, parameters=None):
    """A numeric caller of a CasADi ``Function`` with one dense output.

    Parameters
    ----------
    fn : casadi.Function
    parameters : array_like, optional
        Numbers for ``fn``'s last input (a model's theta, docs/model.md section 2c),
        bound once: the caller then gives the other inputs. The compiled code is
        the same for any numbers.

    Returns
    -------
    callable
        ``call(*inputs) -> ndarray`` (the first output, flattened column-major).
    """
    lib = _library(fn.serialize(), fn)
    if lib is not None:
        try:
            return _CompiledFunction(fn, lib, parameters)
        except (OSError, AttributeError):
            pass
    return _Fallback(fn, parameters)


# ----------------------------------------------------------------------- grid loops
_LOOP = """
int {name}_grid(const casadi_real* a0, const casadi_real* a1, const casadi_real* p,
                casadi_real* out, casadi_int n, casadi_int s0, casadi_int s1,
                casadi_int so, casadi_int* iw, casadi_real* w) {{
  const casadi_real* arg[{n_arg}];
  casadi_real* res[{n_res}];
  casadi_int k;
  {bind}
  for (k = 0; k < n; ++k) {{
    arg[0] = a0 + k * s0;
    {second}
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

    def __init__(self, fn, lib, parameters=None):
        self._f = getattr(lib, f"{fn.name()}_grid")
        self._f.restype = ctypes.c_int
        dp, ip = ctypes.c_void_p, ctypes.c_longlong
        self._f.argtypes = [dp, dp, dp, dp, ip, ip, ip, ip, dp, dp]
        _, _, n_iw, n_w = _work_sizes(fn)
        self._iw = np.zeros(n_iw, dtype=np.int64)
        self._w = np.zeros(n_w)
        self.sizes = [fn.nnz_in(i) for i in range(fn.n_in())]
        self.size_out = fn.nnz_out(0)
        self._theta = _parameters(fn, parameters)

    def __call__(self, out, *args):
        n = out.shape[0]
        a0 = args[0]
        a1 = args[1] if len(args) > 1 else None
        theta = self._theta
        if self._f(a0.ctypes.data, None if a1 is None else a1.ctypes.data,
                   None if theta is None else theta.ctypes.data,
                   out.ctypes.data, n, self.sizes[0],
                   self.sizes[1] if a1 is not None else 0, self.size_out,
                   self._iw.ctypes.data, self._w.ctypes.data):
            raise ArithmeticError("evaluation failed")
        return out


class _GridFallback:
    """The same loop through CasADi's ``Function.map`` (no compiler here); a bound
    input is passed once, and the map repeats it for every column.
    """

    def __init__(self, fn, parameters=None):
        self.fn, self.maps = fn, {}
        theta = _parameters(fn, parameters)
        self._bound = () if theta is None else (theta,)

    def __call__(self, out, *args):
        n = out.shape[0]
        if n not in self.maps:
            self.maps[n] = self.fn.map(n, "thread", 2)
        # columns are the grid intervals
        res = self.maps[n](*[a.T for a in args], *self._bound)
        out[:] = res.full().T
        return out


def grid_function(fn, parameters=None):
    """A caller of a CasADi ``Function`` of one or two dense inputs (and, with
    ``parameters``, a last input the same for every interval) and one dense output,
    evaluated at every interval of a grid.

    Parameters
    ----------
    fn : casadi.Function
    parameters : array_like, optional
        Numbers for ``fn``'s last input, bound once (:func:`fast_function`).

    Returns
    -------
    callable
        ``call(out, a0[, a1]) -> out``: ``a0`` of shape (n, nnz_in(0)) and ``a1`` of
        shape (n, nnz_in(1)), C-contiguous float arrays (row k is interval k); writes
        row k of ``out`` (n, nnz_out(0)) with ``fn(a0[k], a1[k][, parameters])``.
    """
    n_grid = fn.n_in() - (parameters is not None)
    if not 1 <= n_grid <= 2 or fn.n_out() != 1:
        raise ValueError("grid functions take one or two inputs (and the parameters) "
                         "and give one output")
    n_arg, n_res, _, _ = _work_sizes(fn)
    extra = _LOOP.format(
        name=fn.name(), n_arg=max(n_arg, 3), n_res=max(n_res, 1),
        bind=f"arg[{n_grid}] = p;" if parameters is not None else "",
        second="arg[1] = a1 + k * s1;" if n_grid == 2 else "")
    lib = _library(("grid", fn.serialize()), fn, extra)
    if lib is not None:
        try:
            return _GridCompiled(fn, lib, parameters)
        except (OSError, AttributeError):
            pass
    return _GridFallback(fn, parameters)
