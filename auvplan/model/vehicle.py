r"""The 6-DOF vehicle model, written once for numbers and for symbols.

Fossen's form (docs/model.md section 2; Fossen, *Guidance and Control of Ocean Vehicles*,
1994):

.. math::

    \dot\eta = J(\eta)\,\nu, \qquad
    M\dot\nu + C(\nu)\nu + D(\nu)\nu + g(\eta) = \tau,

so that with the state :math:`\chi = (\eta, \nu) \in \mathbb{R}^{12}`

.. math::

    \dot\chi = f(\chi) + G\tau, \quad
    f = \begin{pmatrix} J\nu \\ -M^{-1}(C\nu + D\nu + g) \end{pmatrix}, \quad
    G = \begin{pmatrix} 0_{6\times 6} \\ M^{-1} \end{pmatrix}.

Every function here takes its vector arguments as *sequences of components*: Python
floats, numpy arrays (one row per component, evaluated element-wise, so a ``(12, K)``
array evaluates K states at once), Pyomo expressions (the NLP) or CasADi ``SX``
(derivatives for the shooting method). The arithmetic is the same for all of them;
only ``sin``, ``cos``, ``tan`` and ``abs`` are looked up for the argument type (see
:func:`math_for`). Zero coefficients are skipped so that the symbolic expressions stay
as small as the physics.

The vehicle's numbers (M, M^-1, B, damping, restoring terms, 1 / T_c, the current) are
*parameters* of the compiled code, not constants of it (docs/model.md section 2c):
:attr:`VehicleModel.parameters` is the vector theta of the nonzero ones,
:attr:`VehicleModel.structure` says which they are, and :meth:`VehicleModel.parametric`
is the same model with symbols (CasADi entries of theta, Pyomo parameters) in their
place. Code generated from a parametric model depends on the structure alone, so a
vehicle edited or a new current estimate reuses the compiled kernels of any vehicle
of the same structure.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from auvplan.config.loader import Vehicle
from auvplan.model.dynamics import Dynamics
from auvplan.model.field import SplineField
from auvplan.model.ops import MATH as _MATH
from auvplan.model.ops import NUMPY as _NUMPY
from auvplan.model.ops import math_for


def _lin(coeffs, terms):
    """sum_j coeffs[j] * terms[j], skipping zero coefficients.

    Coefficients are Python floats, or arrays of one value per vehicle of a batch
    (:meth:`VehicleModel.batch`), never symbols.
    """
    out = 0.0
    for c, t in zip(coeffs, terms):
        if c.__class__ is float:
            if c == 0.0:
                continue
            out = out + (t if c == 1.0 else c * t)
        else:
            out = out + c * t
    return out


def _lin_any(a, b):
    """sum_j a[j] * b[j] of two sequences of any type, skipping float zeros."""
    out = 0.0
    for x, y in zip(a, b):
        if (x.__class__ is float and x == 0.0) or (y.__class__ is float and y == 0.0):
            continue
        out = out + x * y
    return out


def _scale(c, t):
    if c.__class__ is float:
        return 0.0 if c == 0.0 else (t if c == 1.0 else c * t)
    return c * t


def _per_vehicle(values):
    """One float if all vehicles agree, else an array over the batch."""
    arr = np.asarray(values, float)
    return float(arr[0]) if np.all(arr == arr[0]) else arr


def cross(a, b):
    """a x b for 3-sequences."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def skew(a) -> np.ndarray:
    """S(a), with S(a) b = a x b (numeric, shape (3, 3))."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rotation(phi, theta, psi, ops=None):
    """Body-to-earth rotation R(phi, theta, psi), zyx Euler angles (docs/model.md section 1).

    Returns
    -------
    list of 3 lists of 3
        Entries of the type of the angles.
    """
    ops = ops or math_for(phi, theta, psi)
    cf, sf = ops.cos(phi), ops.sin(phi)
    ct, st = ops.cos(theta), ops.sin(theta)
    cp, sp = ops.cos(psi), ops.sin(psi)
    return [
        [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
        [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
        [-st, ct * sf, ct * cf],
    ]


def kinematics(eta, nu, ops=None, R=None):
    """eta_dot = J(eta) nu, J = blockdiag(R, T) (docs/model.md section 1).

    Parameters
    ----------
    eta : sequence of 6
        (x, y, z, phi, theta, psi), m and rad.
    nu : sequence of 6
        (u, v, w, p, q, r), m/s and rad/s.
    R : list of 3 lists of 3, optional
        :func:`rotation` of eta, when the caller has it already.

    Returns
    -------
    list of 6
        (x_dot, ..., psi_dot). T is singular at theta = +-pi/2.
    """
    ops = ops or math_for(eta, nu)
    phi, theta = eta[3], eta[4]
    R = rotation(phi, theta, eta[5], ops) if R is None else R
    u, v, w, p, q, r = nu
    sf, cf = ops.sin(phi), ops.cos(phi)
    tt, ct = ops.tan(theta), ops.cos(theta)
    return [
        R[0][0] * u + R[0][1] * v + R[0][2] * w,
        R[1][0] * u + R[1][1] * v + R[1][2] * w,
        R[2][0] * u + R[2][1] * v + R[2][2] * w,
        p + sf * tt * q + cf * tt * r,      # T row 1
        cf * q - sf * r,                    # T row 2
        (sf * q + cf * r) / ct,             # T row 3
    ]


class VehicleModel(Dynamics):
    """Fossen's model of one vehicle: M, C(nu) nu, D(nu) nu, g(eta) and chi_dot.

    Parameters
    ----------
    vehicle : Vehicle
    current : array_like, shape (3,), optional
        v_c, a constant irrotational ocean current in the earth frame, m/s (docs/model.md
        section 2a). The state's velocity nu stays over ground; damping, added mass and
        Coriolis act on the relative velocity nu_r = nu - (R^T v_c, 0).
    field : SplineField, optional
        A current that varies in space (docs/model.md section 2d), added to ``current``:
        v_c(p) north, east, down at the position p = (x, y, z), its coefficients part
        of theta.

    Attributes
    ----------
    M : ndarray, shape (6, 6)
        M = M_RB + M_A, kg and kg m^2.
    Minv : ndarray, shape (6, 6)
    B : ndarray, shape (6, n_u)
        The thruster allocation tau = B u (the identity for a vehicle without
        ``thrusters``: then u = tau).
    G : ndarray, shape (n_x, n_u)
        The constant control fields: [0; M^-1 B], or with a thruster lag [0; diag(1 /
        T_c)] (the command enters through the lag alone).
    nx : int
        The state's size: 12, or 12 + n_u with a thruster lag (the actual thrusts
        follow chi; docs/model.md section 2b).
    """

    def __init__(self, vehicle: Vehicle, current=None, field: SplineField | None = None):
        self.vehicle = vehicle
        self.current = np.zeros(3) if current is None else np.asarray(current, float)
        # None: still water, the terms of the current are left out of the expressions
        self._vc = self.current.tolist() if np.any(self.current) else None
        self.field = field
        # None: no gridded current; else the spline's coefficients, 1/h and o/h
        self._field = None if field is None else field.parameters.tolist()
        rg = np.asarray(vehicle.center_of_gravity, float)
        rb = np.asarray(vehicle.center_of_buoyancy, float)
        self.M = vehicle.mass_matrix  # M_RB + M_A
        self.Minv = np.linalg.inv(self.M)
        self.Minv[np.abs(self.Minv) < 1e-15 * np.abs(self.Minv).max()] = 0.0
        self.B = vehicle.allocation
        self.n_controls = self.B.shape[1]
        # u enters through tau = B u; None: u is tau (no allocation to apply)
        self._B = None if not vehicle.thrusters else self.B.tolist()
        self.G = np.vstack([np.zeros((6, self.n_controls)), self.Minv @ self.B])
        lag = np.asarray(vehicle.time_constant if vehicle.time_constant is not None
                         else np.zeros(self.n_controls), float)
        # None: no lag, u = c; else 1 / T_c per control (u' = (c - u) / T_c)
        self._inv_lag = (1.0 / lag).tolist() if np.any(lag > 0) else None
        self.n_lag = 0 if self._inv_lag is None else self.n_controls
        # a current that varies in time: the plan's clock t is a state, t' = 1, after
        # the lagged thrusts (docs/model.md section 2d)
        self.clock = 12 + self.n_lag if field is not None and "t" in field.axes else None
        self.nx = 12 + self.n_lag + (self.clock is not None)
        if self._inv_lag is not None:
            self.G = np.vstack([np.zeros((12, self.n_controls)), np.diag(1.0 / lag)])
        if self.clock is not None:
            self.G = np.vstack([self.G, np.zeros((1, self.n_controls))])
        W, B = vehicle.weight, vehicle.buoyancy
        self._WB = W - B
        # moments of weight about buoyancy: (x_G W - x_B B, y_G W - y_B B, z_G W - z_B B)
        self._mom = (rg * W - rb * B).tolist()
        self._lin = np.asarray(vehicle.damping_linear, float).tolist()
        self._quad = np.asarray(vehicle.damping_quadratic, float).tolist()
        self._M = self.M.tolist()
        self._Minv = self.Minv.tolist()

    @classmethod
    def batch(cls, vehicles, current=None, field=None, field_scales=None):
        """One model of K vehicles (for sampling): every coefficient that differs is an
        array over the batch, and :meth:`rhs_array` takes states of shape (12, K).

        The physics is the same code as for one vehicle. ``field``: a gridded current
        (:class:`SplineField`), multiplied per vehicle by ``field_scales`` (K,) (a
        forecast's error of scale; ones when omitted).
        """
        currents = (np.zeros((len(vehicles), 3)) if current is None
                    else np.broadcast_to(np.asarray(current, float), (len(vehicles), 3)))
        models = [cls(v, c) for v, c in zip(vehicles, currents)]
        out = cls(vehicles[0], currents[0], field)
        if np.any(currents):  # one current per vehicle (sampled currents)
            out.current = currents
            out._vc = [_per_vehicle(currents[:, i]) for i in range(3)]
        if field is not None and field_scales is not None:
            out._field_scale = np.asarray(field_scales, float)
        if out._inv_lag is not None:  # one lag per vehicle (sampled time constants)
            out._inv_lag = [_per_vehicle([m._inv_lag[j] for m in models])
                            for j in range(len(out._inv_lag))]
        out.M = np.stack([m.M for m in models])
        out.Minv = np.stack([m.Minv for m in models])
        out.G = None  # differs per vehicle
        out._WB = _per_vehicle([m._WB for m in models])
        out._mom = [_per_vehicle([m._mom[i] for m in models]) for i in range(3)]
        out._lin = [_per_vehicle([m._lin[i] for m in models]) for i in range(6)]
        out._quad = [_per_vehicle([m._quad[i] for m in models]) for i in range(6)]
        out._M = [[_per_vehicle([m._M[i][j] for m in models]) for j in range(6)]
                  for i in range(6)]
        out._Minv = [[_per_vehicle([m._Minv[i][j] for m in models]) for j in range(6)]
                     for i in range(6)]
        out.size = len(vehicles)
        return out

    # -- the numbers as parameters (docs/model.md section 2c) -------------------------
    #: The coefficient lists of :meth:`rhs`, in the order of theta. A list of floats or
    #: nested lists; None where the term is absent (still water, no lag, u = tau).
    #: Vehicles of a batched model (:meth:`batch`; None: one vehicle).
    size: int | None = None
    # the coefficients as the physics reads them: floats (or numpy rows of a batched
    # model, or symbols of a parametric one), nested lists of them, or None for a term
    # that is absent
    _M: Any
    _Minv: Any
    _B: Any
    _lin: Any
    _quad: Any
    _WB: Any
    _mom: Any
    _vc: Any
    _inv_lag: Any
    _field: Any
    #: A batch's factors on the gridded current, (K,), or None.
    _field_scale: Any = None
    G: Any

    _COEFFICIENTS = ("_M", "_Minv", "_B", "_lin", "_quad", "_WB", "_mom", "_vc", "_inv_lag",
                     "_field")
    #: Coefficients whose every entry is a parameter, zero or not: a current of
    #: (0.1, 0, 0) and one of (0.1, -0.05, 0) share their code (still water does not),
    #: and so do two forecasts of one structure.
    _DENSE = frozenset({"_vc", "_field"})

    def _layout(self) -> tuple:
        """Per coefficient list of :attr:`_COEFFICIENTS`: its name and the flat
        positions (row-major) of its parameters, or None where it is absent.
        """
        out: list[tuple[str, tuple | None]] = []
        for name in self._COEFFICIENTS:
            value = getattr(self, name)
            if value is None:
                out.append((name, None))
                continue
            flat = np.ravel(np.asarray(value, float))
            keep = (np.arange(flat.size) if name in self._DENSE
                    else np.flatnonzero(flat != 0.0))
            out.append((name, (np.shape(value), tuple(int(i) for i in keep))))
        return tuple(out)

    @property
    def structure(self) -> tuple:
        """What the code generated from :meth:`parametric` depends on: the state's and
        the controls' sizes and, per coefficient, its shape and which entries are
        parameters (hashable; equal for two vehicles whose numbers differ but whose
        zero entries and absent terms are the same).
        """
        return ((self.nx, self.n_controls) + self._layout()
                + (() if self.field is None else (self.field.structure,)))

    @property
    def parameters(self) -> np.ndarray:
        """theta: the coefficients' values at the positions of :attr:`structure`,
        shape (n_theta,).
        """
        parts = [np.ravel(np.asarray(getattr(self, name), float))[list(where[1])]
                 for name, where in self._layout() if where is not None]
        return np.concatenate(parts) if parts else np.zeros(0)

    @property
    def n_parameters(self) -> int:
        """The length of theta (:attr:`parameters`)."""
        return sum(len(where[1]) for _, where in self._layout() if where is not None)

    def parametric(self, theta) -> "VehicleModel":
        """The same model with ``theta[i]`` in place of parameter i of
        :attr:`parameters` (CasADi symbols, Pyomo parameters, or numbers), the zero
        entries kept as 0.0 (skipped by the expressions).

        Parameters
        ----------
        theta : sequence of n_theta
        """
        import copy

        out = copy.copy(self)
        theta = list(theta)
        if len(theta) != self.n_parameters:
            raise ValueError(f"{self.n_parameters} parameters expected, not {len(theta)}")
        at = 0
        for name, where in self._layout():
            if where is None:
                continue
            shape, keep = where
            flat = [0.0] * int(np.prod(shape, dtype=int))
            for i in keep:
                flat[i] = theta[at]
                at += 1
            value: Any
            if len(shape) == 0:
                value = flat[0]
            elif len(shape) == 1:
                value = flat
            else:
                value = [flat[r * shape[1]:(r + 1) * shape[1]] for r in range(shape[0])]
            setattr(out, name, value)
        return out

    # -- the terms of M nu_dot + C nu + D nu + g = tau --------------------------------
    def coriolis(self, nu, ops=None):
        """C(nu) nu in Kirchhoff form: h = M nu, (nu2 x h1, nu2 x h2 + nu1 x h1).

        Equal to Fossen's rigid-body plus added-mass C(nu) matrix times nu, and
        ``nu^T C(nu) nu = 0``.
        """
        h = [_lin(row, nu) for row in self._M]
        nu1, nu2 = nu[:3], nu[3:]
        top = cross(nu2, h[:3])
        rot = cross(nu2, h[3:])
        lin = cross(nu1, h[:3])
        return top + [rot[i] + lin[i] for i in range(3)]

    def damping(self, nu, ops=None):
        """D(nu) nu = -(X_u u + X_uu |u| u, ..., N_r r + N_rr |r| r)."""
        ops = ops or math_for(nu)
        return [-_scale(a, x) if (b.__class__ is float and b == 0.0)
                else -(_scale(a, x) + _scale(b, ops.abs(x) * x))
                for a, b, x in zip(self._lin, self._quad, nu)]

    def restoring(self, eta, ops=None):
        """g(eta), the weight and buoyancy forces and moments (docs/model.md section 2)."""
        ops = ops or math_for(eta)
        sf, cf = ops.sin(eta[3]), ops.cos(eta[3])
        st, ct = ops.sin(eta[4]), ops.cos(eta[4])
        wb = self._WB
        mx, my, mz = self._mom
        ctsf, ctcf = ct * sf, ct * cf
        return [
            _scale(wb, st),
            _scale(-wb, ctsf),
            _scale(-wb, ctcf),
            _scale(-my, ctcf) + _scale(mz, ctsf),
            _scale(mz, st) + _scale(mx, ctcf),
            _scale(-mx, ctsf) + _scale(-my, st),
        ]

    # -- the state equation ------------------------------------------------------------
    def rhs(self, chi, tau, ops=None):
        """chi_dot = f(chi) + G tau.

        Parameters
        ----------
        chi : sequence of n_x
            (eta, nu), nu over ground; with a thruster lag (eta, nu, u), u the actual
            thrusts (docs/model.md section 2b).
        tau : sequence of n_u
            The controls: the thrust (X, Y, Z, K, M, N), N and N m, or for a vehicle
            with thrusters their forces (tau = B u); with a lag, the commands c.
        ops : namespace, optional
            Elementary functions; found from the argument types when omitted.

        Returns
        -------
        list of n_x
            Components of the type of the arguments.
        """
        ops = ops or math_for(chi, tau)
        eta, nu = list(chi[:6]), list(chi[6:12])
        R = rotation(eta[3], eta[4], eta[5], ops)   # once, for J(eta) and R^T v_c
        if self._inv_lag is not None:  # the thrust is the lagged state, tau the command
            command, tau = list(tau), list(chi[12:12 + self.n_lag])
            lag = [(command[j] - tau[j]) * self._inv_lag[j] for j in range(len(tau))]
        clock = None if self.clock is None else chi[self.clock]
        seen = None if self._field is None else self._evaluate_field(eta, ops, clock)
        vcb = (None if self._vc is None and self._field is None
               else self.water_velocity(eta, ops, R, seen))
        nu_r = nu if vcb is None else [nu[i] - vcb[i] for i in range(3)] + nu[3:]
        c = self.coriolis(nu_r, ops)
        d = self.damping(nu_r, ops)
        g = self.restoring(eta, ops)
        if self._B is not None:                       # tau = B u (docs/model.md s. 2)
            tau = [_lin(row, tau) for row in self._B]
        # M nu_r_dot = tau - C(nu_r) nu_r - D(nu_r) nu_r - g   (section 2a)
        force = [tau[i] - c[i] - d[i] - g[i] for i in range(6)]
        acc = [_lin(row, force) for row in self._Minv]
        eta_dot = kinematics(eta, nu, ops, R)
        if vcb is not None:  # nu_dot = nu_r_dot + d/dt (R^T v_c, 0) = nu_r_dot - (w x v_c^b, 0)
            spin = cross(nu[3:], vcb)
            acc = [acc[i] - spin[i] for i in range(3)] + acc[3:]
        if self._field is not None:  # + R^T (dv_c/dp) p', the current met along the path
            rate = self.field_rate(eta, eta_dot[:3], ops, seen)
            acc = [acc[i] + _lin_any([R[0][i], R[1][i], R[2][i]], rate) for i in range(3)] \
                + acc[3:]
        out = eta_dot + acc
        if self._inv_lag is not None:
            out = out + lag                     # u' = (c - u) / T_c (s. 2b)
        return out if self.clock is None else out + [1.0]   # t' = 1 (s. 2d)

    def water_velocity(self, eta, ops=None, R=None, seen=None):
        """v_c^b = R(eta)^T v_c, the current in the body frame (docs/model.md section 2a).

        Returns
        -------
        list of 3
            m/s, of the type of the angles (zeros in still water).
        """
        if self._vc is None and self._field is None:
            return [0.0, 0.0, 0.0]
        ops = ops or math_for(eta)
        R = rotation(eta[3], eta[4], eta[5], ops) if R is None else R
        if self._field is None:
            vc = self._vc
            return [_lin(vc, [R[0][i], R[1][i], R[2][i]]) for i in range(3)]  # (R^T v_c)_i
        vc = self.earth_current(eta, ops, seen)
        return [_lin_any([R[0][i], R[1][i], R[2][i]], vc) for i in range(3)]

    def _evaluate_field(self, eta, ops, t=None):
        from auvplan.model.field import Evaluator

        assert self.field is not None
        cached = self.__dict__.get("_field_evaluator")
        if cached is None or cached[0] is not self._field:  # new numbers or symbols
            cached = (self._field, Evaluator(self.field.structure, self._field))
            self.__dict__["_field_evaluator"] = cached
        values, grads = cached[1]({"x": eta[0], "y": eta[1], "z": eta[2],
                                   "t": 0.0 if t is None else t}, ops)
        k = self._field_scale
        if k is None:
            return values, grads
        return ([None if v is None else k * v for v in values],
                [None if g is None else {a: k * x for a, x in g.items()} for g in grads])

    def earth_current(self, eta, ops=None, seen=None) -> list:
        """v_c(p) in the earth frame (north, east, down), m/s: the constant ``current``
        plus the gridded field at the position (docs/model.md section 2d).
        """
        ops = ops or math_for(eta)
        base = [0.0, 0.0, 0.0] if self._vc is None else list(self._vc)
        if self._field is None:
            return base
        values, _ = self._evaluate_field(eta, ops) if seen is None else seen
        return [b if v is None else b + v for b, v in zip(base, values)]

    def current_at(self, P, t=None) -> np.ndarray:
        """:meth:`earth_current` at positions P (K, 3), at times t (K,) (default 0):
        (K, 3), m/s.
        """
        P = np.atleast_2d(np.asarray(P, float))
        K = len(P)
        eta = [P[:, 0], P[:, 1], P[:, 2]] + [np.zeros(K)] * 3
        seen = (None if self._field is None else
                self._evaluate_field(eta, _NUMPY, np.zeros(K) if t is None else t))
        return np.column_stack([np.broadcast_to(v, (K,))
                                for v in self.earth_current(eta, _NUMPY, seen)])

    def field_rate(self, eta, p_dot, ops=None, seen=None) -> list:
        """dv_c/dt = dv_c/dt (partial) + (dv_c/dp) p', the rate of the current met by
        a vehicle moving at p' over ground (earth frame, m/s^2; docs/model.md
        section 2d).
        """
        ops = ops or math_for(eta)
        if self._field is None:
            return [0.0, 0.0, 0.0]
        _, grads = self._evaluate_field(eta, ops) if seen is None else seen
        names = ("x", "y", "z")
        out = []
        for g in grads:
            if g is None:
                out.append(0.0)
                continue
            rate = _lin_any([g[a] for a in names if a in g],
                            [p_dot[i] for i, a in enumerate(names) if a in g])
            out.append(rate + g["t"] if "t" in g else rate)
        return out

    def relative_velocity(self, chi, t=None) -> np.ndarray:
        """nu_r = nu - (R^T v_c, 0) of states (K, 12 or n_x): the velocity through the
        water, shape (K, 6) (equal to nu in still water). ``t`` (K,): the times, for a
        current that varies in time and states without the clock (default: the clock,
        or 0).
        """
        chi = np.atleast_2d(np.asarray(chi, float))
        nu = chi[:, 6:12].copy()
        if self._vc is not None or self._field is not None:
            if t is None:
                t = (chi[:, self.clock] if self.clock is not None
                     and chi.shape[1] > self.clock else np.zeros(len(chi)))
            seen = (None if self._field is None
                    else self._evaluate_field(list(chi[:, :6].T), _NUMPY, np.asarray(t)))
            nu[:, :3] -= np.array(np.broadcast_arrays(
                *self.water_velocity(list(chi[:, :6].T), _NUMPY, None, seen))).T
        return nu

    def rhs_array(self, chi, tau) -> np.ndarray:
        """Numeric chi_dot as an array.

        Parameters
        ----------
        chi : array_like, shape (12,) or (12, K)
        tau : array_like, shape (n_u,) or (n_u, K)

        Returns
        -------
        ndarray, shape (12,) or (12, K)
        """
        chi = np.asarray(chi, dtype=float)
        tau = np.asarray(tau, dtype=float)
        if chi.ndim == 1 and tau.ndim == 1:
            return np.array(self.rhs(chi.tolist(), tau.tolist(), _MATH))
        if tau.ndim == 1:
            tau = tau[:, None] * np.ones(chi.shape[1:])
        return np.array(np.broadcast_arrays(*self.rhs(list(chi), list(tau), _NUMPY)))

    def kinetic_energy(self, nu) -> np.ndarray:
        """1/2 nu^T M nu, J. ``nu`` of shape (6,) or (6, K)."""
        nu = np.asarray(nu, float)
        return 0.5 * np.einsum("i...,ij,j...->...", nu, self.M, nu)

    def casadi_rhs(self, parametric: bool = True):
        """The state equation as a CasADi function.

        Parameters
        ----------
        parametric : bool
            True: ``F(chi[n_x], tau[n_u], theta[n_theta]) -> chi_dot[n_x]``, theta the
            :attr:`parameters`: the same function for every vehicle of this
            :attr:`structure` (what auvplan compiles). False: ``F(chi, tau)`` with
            this vehicle's numbers as constants.
        """
        import casadi

        n, nx = self.n_controls, self.nx
        chi = casadi.SX.sym("chi", nx)
        tau = casadi.SX.sym("tau", n)
        args = [[chi[i] for i in range(nx)], [tau[i] for i in range(n)]]
        if not parametric:
            return casadi.Function("rhs", [chi, tau], [casadi.vertcat(*self.rhs(*args))],
                                   ["chi", "tau"], ["chi_dot"])
        theta = casadi.SX.sym("theta", self.n_parameters)
        model = self.parametric([theta[i] for i in range(self.n_parameters)])
        return casadi.Function("rhs", [chi, tau, theta], [casadi.vertcat(*model.rhs(*args))],
                               ["chi", "tau", "theta"], ["chi_dot"])
