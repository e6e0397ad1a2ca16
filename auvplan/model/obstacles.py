r"""What the vehicle keeps clear of: the seabed and keep-out zones (docs/model.md
section 2e).

Each is a smooth function of the position p = (x, y, z) that is <= 0 where the vehicle
may be:

* the seabed, :math:`g = z - d(x, y) + A`, with d the bottom's depth as a spline
  (:mod:`auvplan.model.field`) and A the altitude kept;
* a keep-out cylinder over the whole water column,
  :math:`g = 1 - ((x - x_c)^2 + (y - y_c)^2) / r^2`;
* a cylinder over a depth range [top, bottom], with centre depth z_c and half-height
  h, is kept out by the rounded cylinder that contains it,
  :math:`g = 1 - ((\rho^8 + \zeta^8) / 2)^{1/4}`, :math:`\rho^2 = ((x - x_c)^2 + (y - y_c)^2)
  / r^2`, :math:`\zeta = (z - z_c) / h`: it passes through the cylinder's rims and
  bulges at most 9 % of r and h beyond its sides (conservative), and is smooth where
  a cylinder has edges; a range open above is closed above the surface (its top at
  -(bottom + 1)), one open below OPEN_DEPTH under its top.

The NLP holds g <= 0 at every node (:class:`PathConstraints`, with exact first and
second derivatives); :func:`clearance` measures the true shapes (the cylinders, not the
rounded one) for the dense checks of ``verify`` and of both methods' results.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvplan.model.field import SplineField, second_order

#: The rounded cylinder's exponent (on rho^2 and zeta^2, so rho^8 + zeta^8).
ROUNDING = 4
#: Keeps the root of a rounded zone's row smooth at its centre.
ROOT_EPS = 1e-12
#: Where a zone open below ([top, null]) is closed for its rounded shape, m below top.
OPEN_DEPTH = 100.0


@dataclass(frozen=True)
class PathConstraints:
    """g(p) <= 0 of the seabed and the keep-out zones, numbers only.

    Attributes
    ----------
    seabed : SplineField or None
    altitude : float
    zones : tuple of KeepOutZone
    """

    seabed: SplineField | None
    altitude: float
    zones: tuple

    @classmethod
    def of(cls, problem) -> "PathConstraints | None":
        """The problem's, or None when it keeps clear of nothing."""
        if problem.seabed is None and not problem.keep_out:
            return None
        return cls(problem.seabed, float(problem.altitude), tuple(problem.keep_out))

    @property
    def count(self) -> int:
        """Rows per node."""
        return (self.seabed is not None) + len(self.zones)

    def names(self) -> list:
        """What each row keeps clear of, for messages."""
        return ((["the seabed"] if self.seabed is not None else [])
                + [f"keep-out zone {k} at ({z.x:g}, {z.y:g}) m"
                   for k, z in enumerate(self.zones)])

    def expressions(self, p, ops) -> list:
        """g of one position p = (x, y, z) of any type (Pyomo variables for the full
        NLP model): the same functions as :meth:`evaluate`.
        """
        from auvplan.model.field import Evaluator

        out = []
        if self.seabed is not None:
            ev = Evaluator(self.seabed.structure, self.seabed.parameters.tolist())
            depth = ev({a: p["xyz".index(a)] for a in self.seabed.axes}, ops)[0][0]
            out.append(p[2] - depth + self.altitude)
        for z in self.zones:
            rho2 = ((p[0] - z.x) ** 2 + (p[1] - z.y) ** 2) / z.radius ** 2
            if math.isinf(z.top) and math.isinf(z.bottom):
                out.append(1.0 - rho2)
                continue
            top, bottom = self._closed(z)
            zeta = (p[2] - 0.5 * (top + bottom)) / (0.5 * (bottom - top))
            s = 0.5 * (rho2 ** ROUNDING + zeta ** (2 * ROUNDING))
            out.append(1.0 - (s + ROOT_EPS) ** 0.25)
        return out

    @staticmethod
    def _closed(z) -> tuple:
        """[top, bottom] of a zone's rounded shape: an open end is closed where it does
        not matter, above the surface (mirrored) or OPEN_DEPTH below the top.
        """
        bottom = z.bottom if math.isfinite(z.bottom) else z.top + OPEN_DEPTH
        top = z.top if math.isfinite(z.top) else -abs(bottom) - 1.0
        return top, bottom

    def evaluate(self, P: np.ndarray) -> tuple:
        """g, dg/dp and d2g/dp2 at positions P (K, 3): (K, n), (K, n, 3), (K, n, 3, 3)."""
        P = np.atleast_2d(np.asarray(P, float))
        K = P.shape[0]
        g, J, H = [], [], []
        if self.seabed is not None:
            axes = self.seabed.axes
            v, dv, ddv = second_order(self.seabed, P[:, ["xyz".index(a) for a in axes]])
            gj = np.zeros((K, 3))
            hj = np.zeros((K, 3, 3))
            for a, name in enumerate(axes):
                i = "xyz".index(name)
                gj[:, i] = -dv[:, 0, a]
                for b, other in enumerate(axes):
                    hj[:, i, "xyz".index(other)] = -ddv[:, 0, a, b]
            gj[:, 2] = 1.0
            g.append(P[:, 2] - v[:, 0] + self.altitude)
            J.append(gj)
            H.append(hj)
        for z in self.zones:
            dx, dy = P[:, 0] - z.x, P[:, 1] - z.y
            r2 = z.radius ** 2
            rho2 = (dx * dx + dy * dy) / r2
            gj = np.zeros((K, 3))
            hj = np.zeros((K, 3, 3))
            if math.isinf(z.top) and math.isinf(z.bottom):   # the whole water column
                g.append(1.0 - rho2)
                gj[:, 0], gj[:, 1] = -2 * dx / r2, -2 * dy / r2
                hj[:, 0, 0] = hj[:, 1, 1] = -2 / r2
            else:
                top, bottom = self._closed(z)
                zc, h = 0.5 * (top + bottom), 0.5 * (bottom - top)
                zeta = (P[:, 2] - zc) / h
                n = ROUNDING
                # s = (rho^2n + zeta^2n) / 2, its gradient ds and Hessian dds
                s = 0.5 * (rho2 ** n + zeta ** (2 * n))
                a1 = n * rho2 ** (n - 1)          # d(rho2^n)/d(rho2)
                a2 = n * (n - 1) * rho2 ** (n - 2)
                d = np.stack([2 * dx / r2, 2 * dy / r2], axis=1)   # d(rho2)/d(x, y)
                ds = np.zeros((K, 3))
                dds = np.zeros((K, 3, 3))
                ds[:, :2] = 0.5 * a1[:, None] * d
                for i in range(2):
                    for k in range(2):
                        dds[:, i, k] = 0.5 * (a2 * d[:, i] * d[:, k] + a1 * (2 / r2) * (i == k))
                ds[:, 2] = n * zeta ** (2 * n - 1) / h
                dds[:, 2, 2] = n * (2 * n - 1) * zeta ** (2 * n - 2) / h ** 2
                # g = 1 - (s + e)^(1/4): of the order of rho^2 away from the zone, as the
                # whole column's row, so that far nodes do not give huge rows
                q = s + ROOT_EPS
                g.append(1.0 - q ** 0.25)
                gj = -0.25 * q[:, None] ** -0.75 * ds
                hj = -0.25 * (q[:, None, None] ** -0.75 * dds - 0.75 * q[:, None, None] ** -1.75
                              * ds[:, :, None] * ds[:, None, :])
            J.append(gj)
            H.append(hj)
        return np.stack(g, axis=1), np.stack(J, axis=1), np.stack(H, axis=1)


def clearance(problem, P: np.ndarray) -> tuple:
    """How far positions P (K, 3) intrude on the true shapes, m (>= 0).

    Returns
    -------
    tuple
        (largest intrusion, what it is into ("" where none)): the depth below the
        seabed's altitude, or the distance inside a cylinder (to its nearest face).
    """
    P = np.atleast_2d(np.asarray(P, float))
    worst, what = 0.0, ""
    if problem.seabed is not None:
        axes = problem.seabed.axes
        v, _, _ = second_order(problem.seabed, P[:, ["xyz".index(a) for a in axes]])
        below = P[:, 2] - (v[:, 0] - problem.altitude)
        k = int(np.argmax(below))
        if below[k] > worst:
            worst = float(below[k])
            what = (f"the seabed's altitude {problem.altitude:g} m (at x = {P[k, 0]:.3g}, "
                    f"y = {P[k, 1]:.3g} m)")
    for n, z in enumerate(problem.keep_out):
        radial = z.radius - np.hypot(P[:, 0] - z.x, P[:, 1] - z.y)
        vertical = np.minimum(P[:, 2] - z.top, z.bottom - P[:, 2])
        inside = np.minimum(radial, vertical)
        k = int(np.argmax(inside))
        if inside[k] > worst:
            worst = float(inside[k])
            what = f"keep-out zone {n} at ({z.x:g}, {z.y:g}) m"
    return worst, what
