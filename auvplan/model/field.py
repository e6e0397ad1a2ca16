r"""Gridded fields as tensor cubic B-splines whose coefficients are parameters.

A field (a current's three velocity components, or the depth of the seabed) is
represented over a *window* of the data (the part the mission can reach) by a
tensor-product cubic B-spline on a uniform grid of :data:`CAPACITY` coefficients per
axis (docs/model.md section 2d):

.. math::

    v(p) = \sum_{i,j,\dots} c_{ij\dots}\, B(s_x - i)\, B(s_y - j) \cdots, \qquad
    s_a = (p_a - o_a) / h_a,

with :math:`B` the cardinal cubic B-spline,

.. math::

    B(s) = \tfrac16\big[(2 - |s|)_+^3 - 4 (1 - |s|)_+^3\big],

written with ``abs`` alone so that the same code evaluates on floats, numpy arrays,
Pyomo expressions and CasADi symbols, with continuous first and second derivatives
(B, B' and B'' vanish at |s| = 2). The coefficients c, the origin o and the spacing h
are *data*: they are entries of the model's parameter vector theta
(docs/model.md section 2c), so that the compiled kernels depend on which axes and
components a field has (its :attr:`SplineField.structure`), never on the data set's
size or values: a new forecast compiles nothing.

The coefficients interpolate the data resampled onto the window's
``CAPACITY - 2`` nodes (:func:`fit`): exact at those nodes, C2 everywhere, with natural
ends (zero second derivative across the window's edge: the natural cubic spline, which
a test compares with SciPy's ``CubicSpline(bc_type="natural")``).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from auvplan.config.fields import missing_in_window, window_nodes
from auvplan.model.ops import MATH, NUMPY

#: Coefficients per axis of the spline: the window holds CAPACITY - 2 nodes, CAPACITY - 3
#: cells. Part of the compiled structure; the data's own grid is not.
CAPACITY = {"x": 10, "y": 10, "z": 6, "t": 6}
#: The same for a field with all four axes (depth and time), whose compiled code would
#: otherwise be ten times the three-axis one's (the rhs 41 071 CasADi instructions).
CAPACITY_4D = {"x": 8, "y": 8, "z": 4, "t": 4}


def basis(s, ops):
    """B(s) and B'(s) of the cardinal cubic B-spline (docs/model.md section 2d).

    Written on the clamped argument c = (|s + 2| - |s - 2|) / 2 in [-2, 2] with the
    truncated powers x_+ = (x + |x|) / 2,

        6 B = (c + 2)^3 - 4 (c + 1)_+^3 + 6 c_+^3 - 4 (c - 1)_+^3,

    which is B(s) for every s (B, B' and B'' vanish at |c| = 2, so the clamp keeps two
    continuous derivatives) and never divides.

    Parameters
    ----------
    s : float, ndarray or symbol
    ops : namespace with ``abs``
    """
    c = 0.5 * (ops.abs(s + 2.0) - ops.abs(s - 2.0))
    t1 = c + 1.0
    t1 = 0.5 * (t1 + ops.abs(t1))
    t0 = 0.5 * (c + ops.abs(c))
    tm = c - 1.0
    tm = 0.5 * (tm + ops.abs(tm))
    t2 = c + 2.0
    B = (t2 * t2 * t2 - 4.0 * t1 * t1 * t1 + 6.0 * t0 * t0 * t0 - 4.0 * tm * tm * tm) / 6.0
    dB = 0.5 * (t2 * t2 - 4.0 * t1 * t1 + 6.0 * t0 * t0 - 4.0 * tm * tm)
    return B, dB


@dataclass(frozen=True)
class SplineField:
    """A field over a window, as the physics evaluates it.

    Attributes
    ----------
    axes : tuple of str
        The spline's axes, a subsequence of ("t", "z", "x", "y").
    coefficients : ndarray, shape (n_components, CAPACITY[a] ...)
        c, per component given (:attr:`components`).
    origin, spacing : ndarray, shape (n_axes,)
        o and h of each axis: coefficient i sits at o + i h.
    components : tuple of bool
        Which of the field's components are given (north, east, down of a current;
        the depth of a seabed); the others are 0 and left out of the expressions.
    lower, upper : ndarray, shape (n_axes,)
        The window: where the spline holds the data (its first and last node).
    source : str
        The data set and what was done to it, one line (plan files record it).
    """

    axes: tuple
    coefficients: np.ndarray
    origin: np.ndarray
    spacing: np.ndarray
    components: tuple
    lower: np.ndarray
    upper: np.ndarray
    source: str = ""
    notes: tuple = field(default=(), compare=False)

    @property
    def structure(self) -> tuple:
        """What compiled code depends on: the axes, the sizes and the components."""
        return (self.axes, self.coefficients.shape, self.components)

    @property
    def parameters(self) -> np.ndarray:
        """The field's share of theta: coefficients, then 1/h and o/h per axis."""
        return np.concatenate([self.coefficients.ravel(), 1.0 / self.spacing,
                               self.origin / self.spacing])

    @property
    def n_parameters(self) -> int:
        """The length of :attr:`parameters`."""
        return self.coefficients.size + 2 * len(self.axes)

    def extent(self) -> dict:
        """{axis: (lo, hi)} of the window."""
        return {a: (float(lo), float(hi))
                for a, lo, hi in zip(self.axes, self.lower, self.upper)}

    def scaled(self, scale, offset=None) -> "SplineField":
        """scale * v (+ offset, per component) as a field of the same structure."""
        c = np.asarray(scale, float) * self.coefficients
        if offset is not None:   # B-splines sum to one: an offset adds to every c
            c = c + np.asarray(offset, float)[np.asarray(self.components)].reshape(
                (-1,) + (1,) * len(self.axes))
        return SplineField(self.axes, c, self.origin, self.spacing, self.components,
                           self.lower, self.upper, self.source, self.notes)


class Evaluator:
    """The field's value and gradient at a point, on any argument type.

    ``theta`` is the field's share of the parameters (:attr:`SplineField.parameters`)
    as numbers, numpy rows of a batch, or symbols.
    """

    def __init__(self, structure: tuple, theta):
        self.axes, shape, self.components = structure
        self.shape = tuple(shape)
        n_c = int(np.prod(self.shape))
        theta = list(theta)
        d = len(self.axes)
        self.inv_h = theta[n_c:n_c + d]
        self.o_over_h = theta[n_c + d:n_c + 2 * d]
        flat = theta[:n_c]
        per = int(np.prod(self.shape[1:]))
        self.c = [flat[k * per:(k + 1) * per] for k in range(self.shape[0])]
        # numbers: the sums run over the 4 basis functions per axis that are nonzero
        self._numbers = all(isinstance(v, float) for v in theta)
        if self._numbers:
            self._array = np.asarray(flat, float).reshape(self.shape)
            self._strides = [int(np.prod(self.shape[2 + ax:], dtype=int)) for ax in range(d)]

    def _scalar(self, point: dict):
        """:meth:`_local` for one point of Python floats, without arrays."""
        d = len(self.axes)
        combos = [(0, 1.0, [1.0] * d)]   # (flat offset, prod B, per-axis d/da factors)
        for ax, (a, ih, oh) in enumerate(zip(self.axes, self.inv_h, self.o_over_h)):
            s = float(point[a]) * ih - oh
            first = math.floor(s) - 1
            K, stride = self.shape[1 + ax], self._strides[ax]
            terms = []
            for i in range(max(first, 0), min(first + 4, K)):
                B, dB = basis(s - i, MATH)
                terms.append((i * stride, B, dB * ih))
            combos = [(off + o, w * B, [g * (dB if k == ax else B) for k, g in
                                        enumerate(gs)])
                      for off, w, gs in combos for o, B, dB in terms]
        def part(k):
            c = self.c[k]
            val = 0.0
            grad = [0.0] * d
            for off, w, gs in combos:
                coef = c[off]
                val += coef * w
                for ax in range(d):
                    grad[ax] += coef * gs[ax]
            return val, {a: grad[i] for i, a in enumerate(self.axes)}

        return self._by_component(part)

    def _by_component(self, part) -> tuple:
        """(values, gradients) over the field's components, None where one is not
        given, from ``part(k) -> (value, {axis: derivative})`` of the k-th given one.
        """
        values: list[Any] = []
        grads: list[Any] = []
        k = 0
        for given in self.components:
            if not given:
                values.append(None)
                grads.append(None)
                continue
            v, g = part(k)
            values.append(v)
            grads.append(g)
            k += 1
        return values, grads

    def _local(self, point: dict, ops):
        """The same sums over the support alone (B(s - i) = 0 for |s - i| >= 2), for
        numbers: what the full sums give, with 4^d terms instead of prod(CAPACITY).
        """
        d = len(self.axes)
        idx, w, dw = [], [], []
        common = np.broadcast_shapes(*[np.shape(point[a]) for a in self.axes])
        for ax, (a, ih, oh) in enumerate(zip(self.axes, self.inv_h, self.o_over_h)):
            s = np.broadcast_to(np.asarray(point[a], float), common) * ih - oh
            first = np.floor(s).astype(int) - 1
            K = self.shape[1 + ax]
            i = first[None] + np.arange(4).reshape((4,) + (1,) * s.ndim)
            B, dB = basis(s[None] - i, ops if ops.name == "numpy" else NUMPY)
            ok = (i >= 0) & (i < K)
            idx.append(np.clip(i, 0, K - 1))
            w.append(np.where(ok, B, 0.0))
            dw.append(np.where(ok, dB * ih, 0.0))
        scalar = all(np.ndim(point[a]) == 0 for a in self.axes)
        shape = np.broadcast(*[x[0] for x in w]).shape if d else ()
        val = np.zeros((self.shape[0],) + shape)
        grad = np.zeros((d, self.shape[0]) + shape)
        for combo in np.ndindex(*(4,) * d):
            c = self._array[(slice(None),) + tuple(idx[ax][m] for ax, m in enumerate(combo))]
            ws = [w[ax][m] for ax, m in enumerate(combo)]
            prod = np.prod(ws, axis=0) if d else 1.0
            val += c * prod
            for ax in range(d):
                g = dw[ax][combo[ax]]
                for other in range(d):
                    if other != ax:
                        g = g * ws[other]
                grad[ax] += c * g
        if d == 0:
            val = self._array.reshape(-1).copy()
        conv = (lambda x: float(x)) if scalar else (lambda x: x)
        return self._by_component(lambda k: (conv(val[k]), {
            a: conv(grad[i, k]) for i, a in enumerate(self.axes)}))

    def __call__(self, point: dict, ops):
        """(value, gradient) of each component: lists over the field's components
        (None where not given), the gradient a dict {axis: d value / d axis}.

        Parameters
        ----------
        point : dict
            {axis: coordinate} for every axis of the field (m, or s for t).
        """
        if self._numbers and ops.name == "math":
            return self._scalar(point)
        if self._numbers and ops.name == "numpy":
            return self._local(point, ops)
        bases: list[Any] = []
        for a, ih, oh in zip(self.axes, self.inv_h, self.o_over_h):
            s = point[a] * ih - oh
            K = self.shape[1 + len(bases)]
            row = [basis(s - i, ops) for i in range(K)]
            bases.append(([b for b, _ in row], [db * ih for _, db in row]))
        def part(k):
            parts = _contract(self.c[k], bases, self.shape[1:])
            return parts[None], {a: parts[i] for i, a in enumerate(self.axes)}

        return self._by_component(part)


def _contract(c, bases, shape) -> dict:
    """The spline's value and first partial derivatives from flat coefficients c of
    ``shape``: {None: sum c B_i B_j ..., axis index a: the same with B' on axis a},
    contracting the last axis first so that the partial sums are shared.
    """
    terms: dict[Any, list] = {None: list(c)}
    for ax in range(len(shape) - 1, -1, -1):
        n = shape[ax]
        B, dB = bases[ax]
        out: dict[Any, list] = {}
        for key, arr in terms.items():
            rows = len(arr) // n
            out[key] = [_dot(arr[r * n:(r + 1) * n], B) for r in range(rows)]
            if key is None:
                out[ax] = [_dot(arr[r * n:(r + 1) * n], dB) for r in range(rows)]
        terms = out
    return {key: arr[0] for key, arr in terms.items()}


def _dot(a, b):
    out = 0.0
    for x, y in zip(a, b):
        out = out + x * y
    return out


# ------------------------------------------------------------------------ fitting
def prefilter(values: np.ndarray, axis: int) -> np.ndarray:
    """Interpolating cubic B-spline coefficients along one axis with natural ends:
    c with (c[i-1] + 4 c[i] + c[i+1]) / 6 = f[i] and c[-1] = 2 c[0] - c[1],
    c[n] = 2 c[n-1] - c[n-2] (zero second derivative at the ends: the natural cubic
    spline, exact for data linear along the axis), so that c[0] = f[0], c[n-1] = f[n-1].
    """
    v = np.moveaxis(np.asarray(values, float), axis, 0)
    n = v.shape[0]
    f = v.reshape(n, -1)
    c = np.empty_like(f)
    if n <= 2:   # the end rows are all there is: c = f
        c[:] = f
        return np.moveaxis(c.reshape(v.shape), 0, axis)
    # the Thomas algorithm on rows 1..n-2 of (1/6, 4/6, 1/6), c_0 = f_0, c_n-1 = f_n-1
    rhs = f[1:-1].copy()
    rhs[0] -= f[0] / 6.0
    rhs[-1] -= f[-1] / 6.0
    m = n - 2
    diag = np.full(m, 4.0 / 6.0)
    for i in range(1, m):
        w = (1.0 / 6.0) / diag[i - 1]
        diag[i] -= w / 6.0
        rhs[i] -= w * rhs[i - 1]
    x = np.empty_like(rhs)
    x[-1] = rhs[-1] / diag[-1]
    for i in range(m - 2, -1, -1):
        x[i] = (rhs[i] - x[i + 1] / 6.0) / diag[i]
    c[0], c[-1], c[1:-1] = f[0], f[-1], x
    return np.moveaxis(c.reshape(v.shape), 0, axis)


def _resample(c: np.ndarray, values: np.ndarray, nodes: np.ndarray, axis: int):
    """Values along one axis, from the data's nodes c onto ``nodes``: on a uniform axis
    of four nodes or more the same cubic B-spline with natural ends as the field's
    (:func:`prefilter`, :func:`basis`), exact where the nodes coincide; else linear.
    Along every axis in turn it is the tensor-product interpolant.
    """
    if len(c) == len(nodes) and np.allclose(c, nodes, rtol=0, atol=1e-9 * np.ptp(c)):
        return values
    v = np.moveaxis(values, axis, -1)
    d = np.diff(c)
    if len(c) < 4 or not np.allclose(d, d[0], rtol=1e-6):
        out = np.apply_along_axis(lambda row: np.interp(nodes, c, row), -1, v)
        return np.moveaxis(out, -1, axis)
    coeff = np.pad(prefilter(v, v.ndim - 1), [(0, 0)] * (v.ndim - 1) + [(1, 1)],
                   mode="reflect", reflect_type="odd")   # c[-1] = 2 c[0] - c[1]
    s = (np.asarray(nodes, float) - c[0]) / d[0] + 1.0   # in coefficient units
    i = np.arange(coeff.shape[-1])
    B = basis(s[:, None] - i[None, :], NUMPY)[0]          # (len(nodes), n + 2)
    return np.moveaxis(coeff @ B.T, -1, axis)


def fit(data, box: dict, source: str = "", own_grid: bool = False) -> SplineField:
    """The spline of a :class:`~auvplan.config.fields.GridData` over a window.

    The data inside the window (and two nodes beyond) is interpolated (cubic along
    axes of four nodes or more, :func:`_resample`) onto the window's CAPACITY - 2 uniform
    nodes per axis, which the spline interpolates: the data's own values where its grid
    is that fine or coarser, a resampling where it is finer (recorded in ``notes``).

    Parameters
    ----------
    data : GridData
    box : dict
        {axis: (lo, hi)} that the window should cover (clipped to the data).
    own_grid : bool
        Keep the data's own nodes in the window (the seabed: its spline is evaluated
        outside the compiled code, so its size costs nothing there) instead of
        CAPACITY - 2 per axis; a non-uniform axis is resampled at its finest spacing.

    Raises
    ------
    ValueError
        Missing values (NaN, land) among the nodes the window reads, with the first
        one's place.
    """
    windows, notes = [], []
    for a, c in zip(data.axes, data.coords):
        c = np.asarray(c, float)
        lo, hi, sl = window_nodes(c, *box[a])
        if own_grid:   # the data's nodes that cover [lo, hi]
            i0 = max(int(np.searchsorted(c, lo, side="right")) - 1, 0)
            i1 = min(int(np.searchsorted(c, hi, side="left")), len(c) - 1)
            lo, hi = float(c[i0]), float(c[i1])
            step = float(np.min(np.diff(c[i0:i1 + 1])))
            n = int(round((hi - lo) / step)) + 1
            sl = slice(max(i0 - 2, 0), min(i1 + 3, len(c)))
        else:
            n = (CAPACITY_4D if len(data.axes) == 4 else CAPACITY)[a] - 2
        inside = int(np.sum((c >= lo) & (c <= hi)))
        if inside > n:
            notes.append(f"{a}: {inside} data nodes resampled onto {n}")
        windows.append((lo, hi, n, sl))
    given = np.asarray(data.components)
    block = data.values[given][(slice(None),) + tuple(w[3] for w in windows)]
    problem = missing_in_window(data, box)
    if problem:
        raise ValueError(problem)
    nodes = [np.linspace(lo, hi, n) for lo, hi, n, _ in windows]
    coeff = block
    for ax, (c, w, nd) in enumerate(zip(data.coords, windows, nodes)):
        coeff = _resample(np.asarray(c)[w[3]], coeff, nd, ax + 1)
    for ax in range(1, coeff.ndim):
        coeff = prefilter(coeff, ax)
    # one coefficient beyond each end: c[-1] = 2 c[0] - c[1], c[n] = 2 c[n-1] - c[n-2]
    coeff = np.pad(coeff, [(0, 0)] + [(1, 1)] * (coeff.ndim - 1), mode="reflect",
                   reflect_type="odd")
    h = np.array([(nd[-1] - nd[0]) / (len(nd) - 1) for nd in nodes])
    o = np.array([nd[0] for nd in nodes]) - h
    out = SplineField(tuple(data.axes), coeff, o, h, tuple(bool(g) for g in given),
                      np.array([nd[0] for nd in nodes]),
                      np.array([nd[-1] for nd in nodes]), source, tuple(notes))
    if notes:   # how far the resampled spline is from the data at the data's nodes
        sub = [np.asarray(c)[(np.asarray(c) >= w[0]) & (np.asarray(c) <= w[1])]
               for c, w in zip(data.coords, windows)]
        mesh = np.meshgrid(*sub, indexing="ij")
        pts = {a: m.ravel() for a, m in zip(data.axes, mesh)}
        values, _ = Evaluator(out.structure, out.parameters.tolist())(pts, NUMPY)
        masks = tuple((np.asarray(c) >= w[0]) & (np.asarray(c) <= w[1])
                      for c, w in zip(data.coords, windows))
        ref = data.values[given][(slice(None),) + np.ix_(*masks)]
        err = max(float(np.max(np.abs(np.asarray(v) - r.ravel())))
                  for v, r in zip([v for v in values if v is not None], ref))
        scale = float(np.max(np.abs(ref))) or 1.0
        out = dataclasses.replace(out, notes=out.notes + (
            f"the resampled spline is within {err:.2g} of the data at its nodes in the "
            f"window ({100 * err / scale:.0f} % of the largest value)",))
    return out


def basis_second(s):
    """B''(s) of the cardinal cubic B-spline, numbers or arrays (as :func:`basis`)."""
    s = np.asarray(s, float)
    c = np.clip(s, -2.0, 2.0)
    t1, t0, tm = (np.maximum(c + 1.0, 0.0), np.maximum(c, 0.0), np.maximum(c - 1.0, 0.0))
    return (c + 2.0) - 4.0 * t1 + 6.0 * t0 - 4.0 * tm


def second_order(field: SplineField, points: np.ndarray) -> tuple:
    """Value, gradient and Hessian of each component at points, numbers only (the
    seabed's constraint rows of the NLP; the same spline as :class:`Evaluator`).

    Parameters
    ----------
    points : ndarray, shape (K, n_axes)
        Coordinates in the order of ``field.axes``.

    Returns
    -------
    tuple of ndarray
        (K, n_c), (K, n_c, d), (K, n_c, d, d).
    """
    P = np.atleast_2d(np.asarray(points, float))
    K, d = P.shape[0], len(field.axes)
    C = field.coefficients
    idx, w = [], []
    for ax in range(d):
        ih = 1.0 / field.spacing[ax]
        s = (P[:, ax] - field.origin[ax]) * ih
        i = np.floor(s).astype(int)[:, None] - 1 + np.arange(4)[None, :]   # (K, 4)
        ok = (i >= 0) & (i < C.shape[1 + ax])
        B, dB = basis(s[:, None] - i, NUMPY)
        ddB = basis_second(s[:, None] - i)
        idx.append(np.clip(i, 0, C.shape[1 + ax] - 1))
        w.append([np.where(ok, B, 0.0), np.where(ok, dB * ih, 0.0),
                  np.where(ok, ddB * ih * ih, 0.0)])
    val = np.zeros((K, C.shape[0]))
    grad = np.zeros((K, C.shape[0], d))
    hess = np.zeros((K, C.shape[0], d, d))
    for combo in np.ndindex(*(4,) * d):
        c = C[(slice(None),) + tuple(idx[ax][:, m] for ax, m in enumerate(combo))].T

        def weight(orders, combo=combo):
            out = np.ones(K)
            for ax, m in enumerate(combo):
                out = out * w[ax][orders[ax]][:, m]
            return out[:, None]
        val += c * weight([0] * d)
        for a in range(d):
            o = [0] * d
            o[a] = 1
            grad[:, :, a] += c * weight(o)
            for b in range(a, d):
                o2 = [0] * d
                o2[a] += 1
                o2[b] += 1
                hab = c * weight(o2)
                hess[:, :, a, b] += hab
                if b != a:
                    hess[:, :, b, a] += hab
    return val, grad, hess
