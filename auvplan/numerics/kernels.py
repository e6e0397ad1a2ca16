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
import signal
import subprocess
import tempfile
from importlib.resources import files
from pathlib import Path
from typing import NamedTuple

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


#: Generated sources longer than this (characters) are compiled with ``-O1``, shorter
#: ones with ``-O2``. CasADi writes a function as one straight-line C function, and
#: GCC's register allocation grows faster than linearly with its length: the NLP
#: step's Hessian kernel of the survey vehicle in a current (2.45 MB of C) took 112 s
#: at ``-O2`` and 65 s at ``-O1``, and both run in 7.3 ms per call on N = 220 (its
#: Jacobian kernel, 0.62 MB: 0.74 and 0.75 ms; docs/performance.md, "Compiled
#: kernels").
LARGE_SOURCE = 250_000
#: Seconds a compilation may take before the CasADi fallback is used instead.
COMPILE_TIMEOUT = 900

#: The shell around a compilation (:func:`_compile`): the compiler in the background,
#: and a watcher reading the pipe from this process; at the pipe's end (this process is
#: done with the compiler, or died: ``kill -9`` included) the watcher removes the
#: partial library and the generated source and kills the session's group, the
#: compiler's cc1, as and ld with it.
_WATCHED = """exec 3<&0
"$@" <&- &
c=$!
{ read -r _ <&3; rm -rf "$AUVPLAN_PART" "$AUVPLAN_SOURCE"; kill -KILL 0; } &
wait "$c"
"""


def _compile(cmd: list, source: Path, part: Path, lib: Path, timeout: float,
             trailer: bytes = b""):
    """Run the compiler ``cmd``, which reads the directory ``source`` and writes
    ``part``, append ``trailer`` to it, and move ``part`` to ``lib`` (one rename: a
    reader sees the whole library or none), so that none of it outlives this process:
    the compiler in a session of its own, watched through a pipe (:data:`_WATCHED`); a
    batch job killed at any moment leaves neither a compiler running nor a partial
    library nor its source. Raises ``subprocess.CalledProcessError`` or
    ``subprocess.TimeoutExpired``."""
    if os.name != "posix":
        subprocess.run(cmd, check=True, capture_output=True, timeout=timeout)
        with open(part, "ab") as fh:
            fh.write(trailer)
        os.replace(part, lib)
        return
    proc = subprocess.Popen(["sh", "-c", _WATCHED, "sh", *cmd], stdin=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True,
                            # the compiler's own temporary files (its assembly,
                            # its objects) in the source's folder, which the watcher
                            # removes: a compiler killed leaves none in the system's
                            env=dict(os.environ, AUVPLAN_PART=str(part),
                                     AUVPLAN_SOURCE=str(source), TMPDIR=str(source)))
    try:
        code = proc.wait(timeout=timeout)
        if code != 0:
            raise subprocess.CalledProcessError(code, cmd)
        with open(part, "ab") as fh:
            fh.write(trailer)
        os.replace(part, lib)   # before the watcher's end, which removes part
    finally:
        if proc.poll() is None:  # a time-out or an interrupt: end the compiler now
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            part.unlink(missing_ok=True)
        proc.stdin.close()   # the watcher ends (and removes what is left)


def _build_tag(cc: str, opt: str) -> str:
    """What a library depends on besides its source: the compiler and its flags, and
    the versions of auvplan and CasADi (a library of another version is another file,
    never loaded by this one)."""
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
    before it is mapped: loading a truncated library could crash the process."""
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
    stderr)."""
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
    None where it cannot be built."""
    if key not in _LIBS:
        try:
            _LIBS[key] = _build(fn, extra)
        except Exception:  # code generation is an optimisation, never a failure
            _LIBS[key] = None
    return _LIBS[key]


def _parameters(fn, parameters, tail_of: int | None = None) -> np.ndarray | None:
    """The numbers bound to ``fn`` (None: nothing is bound), checked against their
    place: ``fn``'s last input, or with ``tail_of`` the end of that input (an ODE
    function's p, whose first entries the caller gives)."""
    if parameters is None:
        return None
    theta = np.ascontiguousarray(parameters, float).ravel()
    room = fn.nnz_in(fn.n_in() - 1 if tail_of is None else tail_of)
    if theta.size > room or (tail_of is None and theta.size != room):
        raise ValueError(f"{fn.name()}: {theta.size} parameters for an input of {room}")
    return theta


class _CompiledFunction:
    """ctypes caller of a CasADi-generated function with dense vector inputs/outputs;
    with ``parameters`` its last input holds them, and the caller gives the others."""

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
    input is passed once, and the map repeats it for every column."""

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


# ------------------------------------------------------------------ the ODE stepper
class Domain(NamedTuple):
    """A state's valid domain for an integration: |y[index]| < limit.

    Attributes
    ----------
    index : int
        The bounded component of y.
    limit : float
    """

    index: int
    limit: float

    def __call__(self, y) -> float:
        """Positive inside the domain."""
        return self.limit - abs(y[self.index])


class Steps(NamedTuple):
    """The accepted steps of one DOP853 integration as arrays: step k goes from
    ``t_old[k]`` to ``t[k]``, and its interpolant is SciPy's
    ``Dop853DenseOutput(t_old[k], t[k], y_old[k], F[k])``.

    Attributes
    ----------
    t_old, t : ndarray, shape (S,)
    y_old : ndarray, shape (S, n)
    F : ndarray, shape (S, 7, n)
        The dense output's coefficients.
    """

    t_old: np.ndarray
    t: np.ndarray
    y_old: np.ndarray
    F: np.ndarray

    @classmethod
    def empty(cls, n: int) -> "Steps":
        return cls(np.zeros(0), np.zeros(0), np.zeros((0, n)), np.zeros((0, 7, n)))

    @classmethod
    def of(cls, dense, n: int) -> "Steps":
        """From a list of SciPy ``Dop853DenseOutput`` (one per step, in order)."""
        if not dense:
            return cls.empty(n)
        return cls(np.array([d.t_old for d in dense]), np.array([d.t for d in dense]),
                   np.stack([d.y_old for d in dense]), np.stack([d.F for d in dense]))

    @property
    def count(self) -> int:
        return len(self.t_old)

    @property
    def h(self) -> np.ndarray:
        """The step lengths t - t_old, (S,), as Dop853DenseOutput's."""
        return self.t - self.t_old

    def containing(self, t) -> np.ndarray:
        """Index of the step that contains each time t."""
        k = np.searchsorted(self.t_old, t, side="right") - 1
        return np.clip(k, 0, len(self.t_old) - 1)

    def at(self, ts) -> np.ndarray:
        """y at the times ts, all at once: SciPy's Dop853DenseOutput formula,
        vectorised over the times; (n, len(ts))."""
        k = self.containing(ts)
        x = (ts - self.t_old[k]) / self.h[k]
        # SciPy's nested form y_old + x (F_0 + (1 - x) (F_1 + x (F_2 + ...))) as the
        # sum of F_j times its product of the factors x, 1 - x, x, ... (j + 1 of them)
        n = self.F.shape[1]
        factors = np.where((np.arange(n) % 2 == 0)[None, :], x[:, None], 1.0 - x[:, None])
        basis = np.cumprod(factors, axis=1)                        # (Q, 7)
        y = np.einsum("qj,qjn->nq", basis, self.F[k])
        y += self.y_old[k].T
        return y

    def interpolants(self) -> list:
        """[(t_old, t, Dop853DenseOutput), ...], one per step."""
        from scipy.integrate._ivp.rk import Dop853DenseOutput

        return [(float(a), float(b), Dop853DenseOutput(a, b, y, F))
                for a, b, y, F in zip(self.t_old, self.t, self.y_old, self.F)]


class Integration(NamedTuple):
    """What one DOP853 integration from t = 0 gives (:func:`dop853_function`).

    Attributes
    ----------
    y : ndarray, shape (n,)
        The state at ``t_bound``.
    samples : ndarray, shape (len(at), n)
        The state at the times ``at``, from the dense output (empty without them).
    steps : Steps or None
        Every accepted step and its interpolant, with ``keep``.
    n_steps : int
        Accepted steps.
    """

    y: np.ndarray
    samples: np.ndarray
    steps: Steps | None
    n_steps: int

    @classmethod
    def standing(cls, y0, at=None, keep=False) -> "Integration":
        """The integration over no time: y0 at the end and at every sample."""
        n_at = 0 if at is None else len(at)
        return cls(y0.copy(), np.repeat(y0[None], n_at, axis=0),
                   Steps.empty(len(y0)) if keep else None, 0)


class IntegrationError(Exception):
    """An integration stopped: ``reason`` is "failed", "domain" or "non-finite"."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


def _scipy_dop853_coefficients():
    """SciPy's module of DOP853 coefficients (``scipy.integrate._ivp.
    dop853_coefficients``, which imports numpy alone), read from SciPy's own file
    without importing ``scipy.integrate``: that package's import (0.6 s, and with
    Pyomo loaded another 0.5 s for the SciPy modules Pyomo then imports, measured
    2026-12-21) would otherwise be a quarter of an ``auvplan nlp`` command on a small
    mission. Where the file is not where it is expected, the module is imported."""
    import importlib.util

    spec = importlib.util.find_spec("scipy")
    for folder in (spec.submodule_search_locations or []) if spec else []:
        path = Path(folder) / "integrate" / "_ivp" / "dop853_coefficients.py"
        if path.is_file():
            here = importlib.util.spec_from_file_location(
                "auvplan._scipy_dop853_coefficients", path)
            module = importlib.util.module_from_spec(here)
            here.loader.exec_module(module)
            return module
    from scipy.integrate._ivp import dop853_coefficients

    return dop853_coefficients


def _tableau() -> np.ndarray:
    """SciPy's DOP853 tableau, packed as dop853.c reads it: A (16 x 16), C, B, E3, E5,
    D (4 x 16)."""
    c = _scipy_dop853_coefficients()
    parts = [c.A, c.C, c.B, c.E3, c.E5, c.D]
    shapes = [(16, 16), (16,), (12,), (13,), (13,), (4, 16)]
    for part, shape in zip(parts, shapes):
        if np.shape(part) != shape:  # a SciPy whose method changed: use SciPy itself
            raise ValueError(f"unexpected DOP853 tableau shape {np.shape(part)}")
    return np.concatenate([np.asarray(a, float).ravel() for a in parts])


def _reference_dop853(fun, y0, t_bound, rtol, atol, at=None, domain=None, keep=False):
    """The integration of :class:`Dop853` with SciPy's own DOP853 stepped from Python
    (the fallback without a compiler, and the reference in the tests)."""
    from scipy.integrate import DOP853

    y0 = np.asarray(y0, float)
    if t_bound <= 0.0:
        return Integration.standing(y0, at, keep)
    solver = DOP853(fun, 0.0, y0, t_bound, rtol=rtol, atol=atol)
    # the steps call ``fun`` itself, without OdeSolver's two wrapping layers (an
    # evaluation counter and a dtype conversion: ``fun`` returns a new float array
    # of y's size already)
    solver.fun = fun
    samples, k, n_steps = [], 0, 0
    steps = [] if keep else None
    while solver.status == "running":
        message = solver.step()
        if solver.status == "failed":
            raise IntegrationError("failed", f"integration failed: {message}")
        n_steps += 1
        if keep:
            steps.append(solver.dense_output())
        if domain is not None and domain(solver.y) <= 0.0:
            raise IntegrationError("domain", "the state left the model's valid domain")
        if at is not None and k < len(at) and at[k] <= solver.t:
            j = int(np.searchsorted(at, solver.t, side="right"))
            samples.append(solver.dense_output()(at[k:j]).T)
            k = j
    y = solver.y
    if not np.all(np.isfinite(y)):
        raise IntegrationError("non-finite", "integration failed: a non-finite state")
    n_at = 0 if at is None else len(at)
    out = np.vstack(samples) if samples else np.zeros((n_at, y.size))
    return Integration(y, out, Steps.of(steps, y.size) if keep else None, n_steps)


class _Dop853Compiled:
    """ctypes caller of ``auvplan_dop853`` (dop853.c) for one right-hand side."""

    _CODES = {1: ("failed", "integration failed: the right-hand side could not be "
                  "evaluated"),
              2: ("failed", "integration failed: Required step size is less than "
                  "spacing between numbers."),
              3: ("domain", "the state left the model's valid domain"),
              4: ("non-finite", "integration failed: a non-finite state")}

    def __init__(self, fn, lib, tableau, parameters=None):
        self._theta = _parameters(fn, parameters, tail_of=1)
        self._f = lib.auvplan_dop853
        self._f.restype = ctypes.c_int
        dp, ip, dbl = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_double
        self._f.argtypes = [ip, dp, dp, dbl, dbl, dp, dp, dp, ip, dp, ip, dbl, ip, ip,
                            dp, dp, dp, dp, dp, dp]
        _, _, n_iw, n_w = _work_sizes(fn)
        self.n = fn.nnz_in(0)
        self._iw = np.zeros(n_iw, dtype=np.int64)
        self._w = np.zeros(n_w)
        self._tab = tableau
        self._work = np.zeros(27 * self.n)  # K (16 n), y, y_new, tmp, scale, F (7 n)
        self._counts = np.zeros(3, dtype=np.int64)
        self._cap = 256
        self._rec = None
        # the fixed buffers' addresses, taken once (an integration of the Hessian's
        # adjoint is a few steps: per-call overhead counts)
        self._fixed = tuple(a.ctypes.data for a in (self._tab, self._counts, self._work,
                                                    self._iw, self._w))
        self._no_at = np.zeros(0)
        self._chain = lib.auvplan_dop853_chain
        self._chain.restype = ctypes.c_int
        self._chain.argtypes = [ip, ip, ip, dp, dp, dp, dp, dbl, dbl, dbl, dp, dp, ip, dp,
                                dp, dp, dp, dp, dp, dp, dp]
        self._scratch = np.zeros(2 * self.n)   # the chain's atol and y buffers

    def __call__(self, p, y0, t_bound, rtol, atol, at=None, domain=None, keep=False):
        n = self.n
        y0 = np.ascontiguousarray(y0, float)
        if t_bound <= 0.0:
            return Integration.standing(y0, at, keep)
        p = _with_parameters(p, self._theta)
        atol = (np.full(n, float(atol)) if np.ndim(atol) == 0
                else np.ascontiguousarray(atol, float))
        at = self._no_at if at is None else np.ascontiguousarray(at, float)
        y_at = np.empty((len(at), n))
        y_end = np.empty(n)
        index, limit = (-1, 0.0) if domain is None else (int(domain.index),
                                                          float(domain.limit))
        tab, counts, work, iw, w = self._fixed
        while True:
            if keep and (self._rec is None or self._rec.shape[0] < self._cap):
                self._rec = np.zeros((self._cap, 2 + 8 * n))
            rec = self._rec.ctypes.data if keep else work  # unused without keep
            code = self._f(n, p.ctypes.data, y0.ctypes.data, float(t_bound), float(rtol),
                           atol.ctypes.data, tab, at.ctypes.data, len(at),
                           y_at.ctypes.data, index, limit, int(keep),
                           self._cap if keep else 0, rec, counts, y_end.ctypes.data,
                           work, iw, w)
            if code != 5:
                break
            self._cap *= 4  # more steps than records: again with room for them
        if code:
            raise IntegrationError(*self._CODES[code])
        n_steps = int(self._counts[0])
        steps = None
        if keep:   # the records (t_old, t, y_old[n], F[7 n]), copied out of the buffer
            r = self._rec[: int(self._counts[1])].copy()
            steps = Steps(r[:, 0], r[:, 1], r[:, 2:2 + n], r[:, 2 + n:].reshape(-1, 7, n))
        return Integration(y_end, y_at, steps, n_steps)


    def chain(self, P, lengths, jumps, y0, rtol, atol_factor, atol_floor, at):
        """Pieces integrated one after the other in one C call (dop853.c,
        ``auvplan_dop853_chain``; :meth:`_Dop853Fallback.chain` is the same in Python).

        Parameters
        ----------
        P : ndarray, shape (K, n_p)
            Each piece's parameters.
        lengths : ndarray, shape (K,)
            Each piece's duration (> 0).
        jumps : ndarray, shape (K, n) or None
            Added to y before each piece.
        y0 : ndarray, shape (n,)
        rtol, atol_factor, atol_floor : float
            A piece's atol is ``atol_factor * max(atol_floor, max |y|)`` at its start.
        at : ndarray, shape (K, G)
            Each piece's sample times, increasing in (0, length].

        Returns
        -------
        y : ndarray, shape (n,)
            The state at the end of the last piece.
        samples : ndarray, shape (K, G, n)
        """
        n = self.n
        P = _with_parameters(P, self._theta)
        lengths = np.ascontiguousarray(lengths, float)
        at = np.ascontiguousarray(at, float)
        K, G = at.shape
        y0 = np.ascontiguousarray(y0, float)
        jumps_p = None if jumps is None else np.ascontiguousarray(jumps, float)
        y_at = np.empty((K, G, n))
        y_end = np.empty(n)
        tab, counts, work, iw, w = self._fixed
        code = self._chain(n, P.shape[1], K, P.ctypes.data, lengths.ctypes.data,
                           None if jumps_p is None else jumps_p.ctypes.data,
                           y0.ctypes.data, float(rtol), float(atol_factor),
                           float(atol_floor), tab, at.ctypes.data, G, y_at.ctypes.data,
                           self._scratch.ctypes.data, self._scratch[n:].ctypes.data,
                           counts, y_end.ctypes.data, work, iw, w)
        if code:
            raise IntegrationError(*self._CODES[code])
        return y_end, y_at


def _chain_in_python(integrate, P, lengths, jumps, y0, rtol, atol_factor, atol_floor,
                     at):
    """:meth:`_Dop853Compiled.chain` piece by piece through ``integrate``."""
    y = np.asarray(y0, float).copy()
    out = np.empty((len(lengths), at.shape[1], y.size))
    for k in range(len(lengths)):
        if jumps is not None:
            y = y + jumps[k]
        atol = atol_factor * max(atol_floor, float(np.abs(y).max()))
        run = integrate(P[k], y, lengths[k], rtol, atol, at=at[k])
        out[k] = run.samples
        y = run.y
    return y, out


def _with_parameters(p, theta) -> np.ndarray:
    """p (n_p,) or (K, n_p) with theta appended to each row, C-contiguous."""
    p = np.asarray(p, float)
    if theta is None or theta.size == 0:
        return np.ascontiguousarray(p)
    if p.ndim == 1:
        return np.concatenate([p, theta])
    return np.ascontiguousarray(np.hstack([p, np.broadcast_to(theta, (len(p), theta.size))]))


class _Dop853Fallback:
    """:func:`_reference_dop853` on ``fn``'s CasADi calls (no compiler here)."""

    def __init__(self, fn, parameters=None):
        self.call = fast_function(fn)
        self._theta = _parameters(fn, parameters, tail_of=1)

    def __call__(self, p, y0, t_bound, rtol, atol, at=None, domain=None, keep=False):
        p = _with_parameters(p, self._theta)
        call = self.call

        def fun(t, y):
            return call(y, p, t)

        return _reference_dop853(fun, y0, t_bound, rtol, atol, at, domain, keep)

    def chain(self, P, lengths, jumps, y0, rtol, atol_factor, atol_floor, at):
        """:meth:`_Dop853Compiled.chain`, stepped by SciPy (each row of P gets the
        parameters in :meth:`__call__`)."""
        return _chain_in_python(self, P, lengths, jumps, y0, rtol, atol_factor,
                                atol_floor, np.asarray(at, float))


def dop853_function(fn, parameters=None):
    """An integrator of y' = fn(y, p, t) from t = 0 with SciPy's DOP853 method.

    Where a C compiler exists, SciPy's method runs in C (``dop853.c``: its tableau,
    initial step, step-size control, error norm and dense output, without the Python
    overhead of each step: measured in docs/performance.md); elsewhere SciPy's
    ``DOP853`` itself steps it.

    Parameters
    ----------
    fn : casadi.Function
        Inputs y (n,), p (n_p,), t (scalar); one dense output y_dot (n,).
    parameters : array_like, optional
        Numbers that end fn's p (a model's theta, docs/model.md section 2c), bound
        once: the caller gives the rest of p (the first n_p - len(parameters)).

    Returns
    -------
    callable
        ``integrate(p, y0, t_bound, rtol, atol, at=None, domain=None, keep=False) ->
        Integration``: ``at`` increasing times in (0, t_bound] to sample, ``domain``
        a :class:`Domain` checked after every step, ``keep`` to return every step's
        interpolant. Raises :class:`IntegrationError`.
    """
    if fn.n_in() != 3 or fn.n_out() != 1 or fn.nnz_out(0) != fn.nnz_in(0):
        raise ValueError("an ODE function takes (y, p, t) and gives y_dot")
    n_arg, n_res, _, _ = _work_sizes(fn)
    try:
        tableau = _tableau()
        source = files("auvplan.numerics").joinpath("dop853.c").read_text()
    except (ValueError, ImportError, OSError):
        return _Dop853Fallback(fn, parameters)
    extra = (f"\n#define AUVPLAN_RHS {fn.name()}\n#define AUVPLAN_NARG {max(n_arg, 3)}\n"
             f"#define AUVPLAN_NRES {max(n_res, 1)}\n" + source)
    lib = _library(("dop853", fn.serialize()), fn, extra)
    if lib is not None:
        try:
            return _Dop853Compiled(fn, lib, tableau, parameters)
        except (OSError, AttributeError):
            pass
    return _Dop853Fallback(fn, parameters)
