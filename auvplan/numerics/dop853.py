"""DOP853 in C around a generated right-hand side (:func:`dop853_function`), and SciPy's
own DOP853 stepped from Python where no compiler is found: the same method (its
tableau, :mod:`.dop853_tableau`; initial step, step-size control, error norm and dense
output), only slower.
"""
from __future__ import annotations

import ctypes
from importlib.resources import files
from typing import NamedTuple

import numpy as np

from auvplan.numerics.kernels import _library, _parameters, _work_sizes, fast_function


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
        """No steps, for states of n components."""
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
        """The number of steps."""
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
        vectorised over the times; (n, len(ts)).
        """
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


def _tableau() -> np.ndarray:
    """The DOP853 tableau packed as dop853.c reads it (:mod:`.dop853_tableau`, imported
    here: only a compiled stepper needs it, not a command's start).
    """
    from auvplan.numerics import dop853_tableau

    return dop853_tableau.packed()


def _reference_dop853(fun, y0, t_bound, rtol, atol, at=None, domain=None, keep=False):
    """The integration of :class:`Dop853` with SciPy's own DOP853 stepped from Python
    (the fallback without a compiler, and the reference in the tests).
    """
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


class ChainTolerances(NamedTuple):
    """The tolerances of a chain of pieces: rtol, and each piece's atol as
    ``atol_factor * max(atol_floor, max |y|)`` of its start.
    """

    rtol: float
    atol_factor: float
    atol_floor: float


def _chain_in_python(integrate, P, lengths, jumps, y0, tol: ChainTolerances, at):
    """:meth:`_Dop853Compiled.chain` piece by piece through ``integrate``."""
    rtol, atol_factor, atol_floor = tol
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
        parameters in :meth:`__call__`).
        """
        return _chain_in_python(self, P, lengths, jumps, y0,
                                ChainTolerances(rtol, atol_factor, atol_floor),
                                np.asarray(at, float))


def dop853_function(fn, parameters=None):
    """An integrator of y' = fn(y, p, t) from t = 0 with SciPy's DOP853 method.

    Where a C compiler exists, SciPy's method runs in C (``dop853.c``: its tableau,
    initial step, step-size control, error norm and dense output, without the Python
    overhead of each step: docs/performance.md); elsewhere SciPy's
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
