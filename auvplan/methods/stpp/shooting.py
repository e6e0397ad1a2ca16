r"""Multiple-arc shooting with exact first derivatives (variational equations).

The control is piecewise constant: arc i (i = 0..p) has duration xi_i >= 0 and thrust
tau^i. Optionally a *ramp* of fixed duration S joins arc i to arc i+1, on which the
thrust moves linearly from tau^i to tau^{i+1} (thrusters cannot switch instantly).
The decision vector is

    z = (xi_0, ..., xi_p, tau^0, ..., tau^p)                     (7 (p+1) entries)

and the final time is t_f = sum(xi) + p S.

Each segment is integrated with SciPy's DOP853 together with its sensitivities:

    x' = F(x, u),   Phi' = A Phi,   Psi' = A Psi + B        (constant arc)
    Psi_a' = A Psi_a + (1 - s) B,   Psi_b' = A Psi_b + s B   (ramp, s = t / S)

with A = dF/dx and B = dF/du from CasADi (one symbolic differentiation of the model's
``rhs``), Phi(0) = I, Psi(0) = 0, restarted at every junction. The Jacobian of the
final state follows by the chain rule: J <- Phi J, then the arc's own columns get Psi
(thrust) and F(x_end, tau^i) (duration). One integration gives the final state and
its Jacobian; :class:`Shooting` caches it, since Ipopt asks for them separately.
An arc whose initial state no unknown moves (the first, J_0 = 0, without an initial
ramp) needs no Phi: it is integrated with x and Psi alone, 12 + 72 instead of
12 + 144 + 72 components (docs/performance.md, "The first arc without its transition
matrix").

State limits (docs/methods.md, "State limits") are sampled: with ``path`` set, the
limited components are also returned at M interior points t = s_m xi_i,
s_m = m / (M + 1), of every constant arc, read from DOP853's dense output of the same
integration, with exact derivatives

    d x(s xi_i) / dz = Phi(s xi_i) J_i + [Psi(s xi_i) on tau^i] + [s F(x, tau^i) on xi_i],

J_i the Jacobian of the arc's initial state.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from auvplan.numerics.dop853 import Domain, IntegrationError, dop853_function
from auvplan.numerics.flight import fly_segments
from auvplan.numerics.kernels import fast_function, grid_function

#: atol of the sensitivity components, relative to the state's atol.
SENSITIVITY_ATOL_FACTOR = 1e4
#: rtol of the adjoint's backward integration in the exact Hessian (its atol relative
#: to the largest weight): the Hessian steers Newton steps, and 1e-6 moves it by far
#: less than they need (docs/performance.md).
ADJOINT_RTOL = 1e-6


class Tolerances(NamedTuple):
    """DOP853's tolerances of the arcs' states (the sensitivities' atol is
    :data:`SENSITIVITY_ATOL_FACTOR` times looser).
    """

    rtol: float = 1e-11
    atol: float = 1e-12


#: The arcs' tolerances where none are given.
DEFAULT_TOLERANCES = Tolerances()


class _Ramp(NamedTuple):
    """One linear ramp of the thrust between two arcs (or from the initial thrust)."""

    start: Any               # ua, the thrust at its start
    end: Any                 # ub, at its end
    duration: float          # S, s
    start_column: int | None  # a: the thrust columns of z of ua (None: a fixed thrust)
    end_column: int          # b: those of ub
    duration_column: int | None  # k_S: the column of S where it is an unknown


class _HessianTerms(NamedTuple):
    """What every arc's terms of :meth:`Shooting.lagrangian_hessian` share."""

    curvature: Any           # the system's second-order kernel
    samples: int             # path samples per arc (0: none)
    nodes: np.ndarray        # Gauss-Legendre nodes on [-1, 1]
    weights: np.ndarray      # and their weights


class _HessianArc(NamedTuple):
    """One constant arc of :meth:`Shooting.lagrangian_hessian`."""

    number: int
    duration: float          # xi_i, s
    thrust: np.ndarray       # tau^i
    J_start: np.ndarray      # dx/dz at the arc's start
    steps: Any               # the arc's forward steps (Steps) with their dense output


class ShootingValue(NamedTuple):
    """What one integration of the arcs gives (:meth:`Shooting.evaluate`).

    Attributes
    ----------
    final_state : ndarray, shape (nx,)
    jacobian : ndarray, shape (nx, nz)
    path : ndarray, shape (n_pieces * M * n_c,)
        The limited components at the path samples (piece, sample, component order:
        arc 0, ramp 0, arc 1, ...; empty without ``path``).
    path_jacobian : ndarray, shape (len(path), nz)
    interior : ndarray, shape (n_checkpoints, nx)
        The state at the end of each checkpoint arc (a leg's last arc; docs/methods.md,
        "Waypoints").
    interior_jacobian : ndarray, shape (n_checkpoints, nx, nz)
    """

    final_state: np.ndarray
    jacobian: np.ndarray
    path: np.ndarray
    path_jacobian: np.ndarray
    interior: np.ndarray | None = None
    interior_jacobian: np.ndarray | None = None


class PathSamples(NamedTuple):
    """State components sampled inside every constant arc.

    Attributes
    ----------
    components : ndarray of int
        Indices of the sampled state components.
    samples : int
        M, interior points per arc (at s_m = m / (M + 1) of its duration).
    """

    components: np.ndarray
    samples: int

    @property
    def fractions(self) -> np.ndarray:
        """Where the samples sit inside an arc, as fractions of its duration."""
        return np.arange(1, self.samples + 1) / (self.samples + 1)


class InvalidPoint(Exception):
    """The state left the model's valid domain (or became non-finite) on an arc."""


class ArcSystem:
    """x' = F(x, u) and its variational equations, compiled once with CasADi.

    Parameters
    ----------
    F : casadi.Function
        ``F(x[nx], u[nu], theta[n_theta]) -> x_dot[nx]`` (a model's
        :meth:`~auvplan.model.vehicle.VehicleModel.casadi_rhs`), or ``F(x, u)``.
    rhs : callable, optional
        Numeric ``rhs(x, u) -> x_dot`` (numpy); used for the independent
        re-integration. Defaults to ``F``.
    domain : auvplan.numerics.dop853.Domain, optional
        The valid domain of the state, |x_k| < limit, checked after every step; an
        arc that leaves it makes the point invalid.
    parameters : array_like, shape (n_theta,), optional
        theta, the vehicle's numbers (F's third input; docs/model.md section 2c).
        Every kernel takes them as an input, so the compiled code serves any vehicle
        of F's structure.
    """

    def __init__(self, F, rhs=None, domain=None, parameters=None):
        import casadi as ca

        nx, nu = F.size1_in(0), F.size1_in(1)
        self.nx, self.nu = nx, nu
        n_theta = F.size1_in(2) if F.n_in() > 2 else 0
        theta = ca.SX.sym("theta", n_theta)
        self.parameters = np.asarray(parameters if n_theta else [], float).ravel()
        if self.parameters.size != n_theta:
            raise ValueError(f"F takes {n_theta} parameters, not {self.parameters.size}")
        x = ca.SX.sym("x", nx)
        u = ca.SX.sym("u", nu)
        ua = ca.SX.sym("ua", nu)
        t = ca.SX.sym("t")
        Phi = ca.SX.sym("Phi", nx, nx)
        Psi = ca.SX.sym("Psi", nx, nu)
        Psib = ca.SX.sym("Psib", nx, nu)
        self._fun_theta = theta

        def fun(xx, uu):   # F with the symbolic theta
            return F(xx, uu, theta) if F.n_in() > 2 else F(xx, uu)

        self._fun = fun
        f = fun(x, u)
        A = ca.jacobian(f, x)
        B = ca.jacobian(f, u)
        y = ca.vertcat(x, ca.vec(Phi), ca.vec(Psi))
        # y' of a constant arc, as an ODE y' = g(y, p, t) with p = (tau^i, theta)
        # (outputs densified: the compiled kernels write dense vectors)
        self._arc = ca.Function("arc", [y, ca.vertcat(u, theta), t], [ca.densify(
            ca.vertcat(f, ca.vec(A @ Phi), ca.vec(A @ Psi + B)))])
        # a ramp of duration S, p = (tau^i, tau^{i+1}, 1 / S, theta): u(s) = ua + s (u -
        # ua), s = t / S, here u plays tau^{i+1}
        inv_S = ca.SX.sym("inv_S")
        s = t * inv_S
        ur = ua + s * (u - ua)
        fr = fun(x, ur)
        Ar = ca.jacobian(fr, x)
        Br = ca.substitute(ca.jacobian(f, u), u, ur)
        yr = ca.vertcat(x, ca.vec(Phi), ca.vec(Psi), ca.vec(Psib))
        self._ramp = ca.Function("ramp", [yr, ca.vertcat(ua, u, inv_S, theta), t],
                                 [ca.densify(ca.vertcat(
                                     fr, ca.vec(Ar @ Phi), ca.vec(Ar @ Psi + (1 - s) * Br),
                                     ca.vec(Ar @ Psib + s * Br)))])
        # the same without Phi, for an arc from a state no unknown moves (J_i = 0)
        self._leading = ca.Function("arc_leading", [ca.vertcat(x, ca.vec(Psi)),
                                                    ca.vertcat(u, theta), t],
                                    [ca.densify(ca.vertcat(f, ca.vec(A @ Psi + B)))])
        self._f = ca.Function("f", [x, u, theta], [ca.densify(f)])
        p = self.parameters
        self._f_call = fast_function(self._f, parameters=p)
        self._f_grid = grid_function(self._f, parameters=p)
        #: ``integrate(p, y0, duration, rtol, atol, at, domain, keep)`` of the arcs' and
        #: the ramps' variational equations (:func:`auvplan.numerics.dop853.dop853_function`;
        #: p without theta, which the integrators append)
        self.integrate_arc = dop853_function(self._arc, parameters=p)
        #: the same for y = (x, vec(Psi)): an arc whose transition matrix is not needed
        self.integrate_leading_arc = dop853_function(self._leading, parameters=p)
        self.integrate_ramp = dop853_function(self._ramp, parameters=p)
        self.rhs = rhs or (lambda xx, uu: self._f_call(xx, uu))
        self.domain = domain
        self._second = None

    def second_order(self):
        """The curvature caller, compiled at first use (the exact Hessian of
        :meth:`Shooting.lagrangian_hessian`): ``curvature(x, u, lam)`` -> the Hessian of
        L = lam^T f(x, u) in (x, u), column-major ((nx + nu)^2,), then its gradient
        (nx + nu,).
        """
        if self._second is None:
            import casadi as ca

            nx, nu = self.nx, self.nu
            x, u, lam = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("lam", nx)
            theta = ca.SX.sym("theta", self.parameters.size)
            f = self._fun(x, u)
            w = ca.vertcat(x, u)
            L = ca.dot(lam, f)
            H, g = ca.hessian(L, w)
            curvature = ca.Function("curvature", [x, u, lam, self._fun_theta],
                                    [ca.densify(ca.vertcat(ca.vec(H), g))])
            # the same on a grid of points: inputs (x, lam) stacked, u, theta
            xl = ca.vertcat(x, lam)
            self._curvature_grid = grid_function(ca.Function(
                "curvature_grid", [xl, u, theta],
                [curvature(xl[:nx], u, xl[nx:], theta)]), parameters=self.parameters)
            # the adjoint backward over one forward step, in tau = t_hi - t:
            # d lambda / d tau = f_x(x(t), u)^T lambda, x(t) DOP853's interpolant of
            # the step (SciPy's Dop853DenseOutput: t_old, h, y_old, F rows 0..6)
            tau = ca.SX.sym("tau")
            t_hi, t_old, h = ca.SX.sym("t_hi"), ca.SX.sym("t_old"), ca.SX.sym("h")
            x_old, Fs = ca.SX.sym("x_old", nx), ca.SX.sym("F", nx, 7)
            r = (t_hi - tau - t_old) / h
            xt = ca.SX.zeros(nx)
            for k in range(7):
                xt = (xt + Fs[:, 6 - k]) * (r if k % 2 == 0 else 1 - r)
            xt = xt + x_old
            f_x_lam = ca.substitute(ca.jtimes(f, x, lam, True), x, xt)
            adjoint = ca.Function("adjoint", [lam, ca.vertcat(u, t_hi, t_old, h, x_old,
                                                             ca.vec(Fs), self._fun_theta),
                                              tau],
                                  [ca.densify(f_x_lam)])
            self._second = fast_function(curvature, parameters=self.parameters)
            self.integrate_adjoint = dop853_function(adjoint, parameters=self.parameters)
        return self._second

    def f_many(self, X, u) -> np.ndarray:
        """f(x, u) at the columns of X (nx, Q): (nx, Q)."""
        Q = X.shape[1]
        out = np.empty((Q, self.nx))
        U = np.ascontiguousarray(np.broadcast_to(np.asarray(u, float), (Q, self.nu)))
        return self._f_grid(out, np.ascontiguousarray(X.T), U).T

    def curvature_many(self, X, u, L) -> np.ndarray:
        """The ``curvature`` of :meth:`second_order` at the columns of X and L (nx, Q):
        ((nx + nu)^2 + nx + nu, Q).
        """
        self.second_order()
        Q, nw = X.shape[1], self.nx + self.nu
        out = np.empty((Q, nw * nw + nw))
        U = np.ascontiguousarray(np.broadcast_to(np.asarray(u, float), (Q, self.nu)))
        XL = np.ascontiguousarray(np.vstack([X, L]).T)
        return self._curvature_grid(out, XL, U).T

    def f(self, x, u) -> np.ndarray:
        """The right-hand side f(x, u), (nx,)."""
        return self._f_call(x, u)


class Shooting:
    """Final state and its exact Jacobian as functions of the arcs.

    Parameters
    ----------
    system : ArcSystem
    x0 : ndarray, shape (nx,)
    switches : int
        p (p + 1 arcs).
    ramp : float
        S, duration of each junction ramp, s (0: the thrust jumps).
    rtol, atol : float
        DOP853 tolerances.
    path : PathSamples, optional
        State components to sample inside every constant arc (state limits).
    initial : ndarray, shape (nu,), optional
        With it the ramps are unknowns (rate-limited thrusters; docs/methods.md,
        "Thruster rate limits"): z ends with p + 1 ramp durations (S_-1, S_0, ...,
        S_p-1), S_-1 the ramp from this initial thrust to tau^0, S_i the junction
        after arc i; ``ramp`` is then unused.
    checkpoints : sequence of int, optional
        Arcs after whose constant part the state and its Jacobian are recorded (the
        legs' ends of a mission with waypoints: :attr:`ShootingValue.interior`).
    """

    def __init__(self, system: ArcSystem, x0, switches: int, ramp: float = 0.0,
                 tol: Tolerances = DEFAULT_TOLERANCES, path: PathSamples | None = None,
                 initial=None, checkpoints=()):
        self.system, self.x0 = system, np.asarray(x0, float)
        self.checkpoints = tuple(int(i) for i in checkpoints)
        self.path = path if path is not None and len(path.components) else None
        self.p, self.ramp = int(switches), float(ramp)
        self.rtol, self.atol = tol
        self.n_arcs = self.p + 1
        self.initial = None if initial is None else np.asarray(initial, float)
        self.n_ramps = self.n_arcs if self.initial is not None else 0
        self.nz = self.n_arcs * (1 + system.nu) + self.n_ramps
        self._key: Any = None
        self._value: Any = None
        self.integrations = 0
        #: keep each constant arc's dense output (for :meth:`lagrangian_hessian`)
        self.keep_dense = False
        self._dense: dict = {}

    # -- decision vector -----------------------------------------------------------
    def split(self, z):
        """(durations (p+1,), thrusts (p+1, nu)) from z."""
        z = np.asarray(z, float)
        n, nu = self.n_arcs, self.system.nu
        return z[:n], z[n:n + n * nu].reshape(n, nu)

    def ramps(self, z) -> np.ndarray:
        """The ramp durations: (p + 1,) unknowns (S_-1, S_0, ...) with ``initial``; else
        (p,) of the fixed ``ramp`` (empty when it is 0).
        """
        if self.initial is not None:
            return np.asarray(z, float)[self.nz - self.n_ramps:]
        return np.full(self.p if self.ramp > 0.0 else 0, self.ramp)

    def join(self, durations, thrusts, ramps=None) -> np.ndarray:
        """z from the durations, the thrusts and the ramps."""
        parts = [np.asarray(durations, float).ravel(), np.asarray(thrusts, float).ravel()]
        if self.initial is not None:
            parts.append(np.asarray(ramps, float).ravel())
        return np.concatenate(parts)

    def final_time(self, z) -> float:
        """t_f of z: the durations and the ramps, s."""
        return float(np.sum(self.split(z)[0]) + np.sum(self.ramps(z)))

    # -- integration -----------------------------------------------------------------
    @property
    def _samples(self) -> PathSamples:
        """The path samples, where there are some (the callers' condition)."""
        assert self.path is not None
        return self.path

    @property
    def n_path(self) -> int:
        """Number of path-sample values (0 without ``path``)."""
        if self.path is None:
            return 0
        pieces = self.n_arcs + len(self.ramps(np.zeros(self.nz)))
        return pieces * self.path.samples * len(self.path.components)

    def _integrate(self, integrate, p, y0, duration, at=None):
        """y(duration) of the variational equations ``integrate`` (an
        :attr:`ArcSystem.integrate_arc`, ``integrate_leading_arc`` or
        ``integrate_ramp``) with parameters p from y(0) = y0; with ``at`` (increasing
        times in (0, duration)) also y at those times from the dense output: (y_end,
        (len(at), y.size)). With :attr:`keep_dense` the steps' interpolants are left in
        ``self._steps``.
        """
        # step control led by the state: the sensitivities ride on the same steps with
        # an absolute tolerance SENSITIVITY_ATOL_FACTOR times looser (fewer steps, the
        # state and the sensitivities still to rtol; tests/test_stpp.py)
        atol = np.full(y0.size, self.atol * SENSITIVITY_ATOL_FACTOR)
        atol[: self.system.nx] = self.atol
        # the domain is checked after every step, and an arc that leaves it makes the
        # point invalid (where it left does not matter)
        try:
            run = integrate(p, y0, max(duration, 0.0), self.rtol, atol, at=at,
                            domain=self.system.domain, keep=self.keep_dense)
        except IntegrationError as exc:
            raise InvalidPoint(str(exc)) from None
        self._steps = run.steps
        return run.y if at is None else (run.y, run.samples)

    def evaluate(self, z):
        """Final state and its Jacobian at z (cached).

        Returns
        -------
        ShootingValue
            ``(final_state (nx,), jacobian (nx, nz), path, path_jacobian)``.

        Raises
        ------
        InvalidPoint
        """
        z = np.asarray(z, float)
        key = z.tobytes()
        if key == self._key:
            if isinstance(self._value, InvalidPoint):
                raise self._value
            return self._value
        try:
            value = self._evaluate(z)
        except InvalidPoint as exc:
            self._key, self._value = key, exc
            raise
        self._key, self._value = key, value
        return value

    def _evaluate(self, z):
        sysm = self.system
        nx, nu, n = sysm.nx, sysm.nu, self.n_arcs
        xi, taus = self.split(z)
        S = self.ramps(z)
        variable = self.initial is not None
        self.integrations += 1
        self._dense = {}
        # (state at the end, transition matrix) of each constant arc; None for the
        # first where it is integrated without (a leading arc)
        self.trace = []
        x = self.x0.copy()
        J = np.zeros((nx, self.nz))
        eye = np.eye(nx).ravel(order="F")
        path: list = []
        path_J: list = []
        inner: list = []
        inner_J: list = []
        if variable:  # the ramp from the initial thrust to tau^0 (S_-1)
            ramp = _Ramp(self.initial, taus[0], S[0], None, 0, self.nz - self.n_ramps)
            x, J = self._ramp(x, J, ramp, path, path_J)
        for i in range(n):
            # constant arc i; the first, from a state that no unknown moves (J_0 = 0:
            # no initial ramp), without Phi, which would multiply zeros (the later
            # arcs keep theirs: Shooting.trace gives every one after the first)
            leading = i == 0 and not J.any()
            if leading:
                y0 = np.concatenate([x, np.zeros(nx * nu)])
                integrate = sysm.integrate_leading_arc
            else:
                y0 = np.concatenate([x, eye, np.zeros(nx * nu)])
                integrate = sysm.integrate_arc
            J_start = J.copy()
            self._steps = None
            if self.path is None:
                y = self._integrate(integrate, taus[i], y0, xi[i])
            else:
                s = self._samples.fractions
                y, ys = self._integrate(integrate, taus[i], y0, xi[i], at=s * xi[i])
                path_value, path_jac = self._path_rows(ys, s, J, i, taus[i])
                path.append(path_value)
                path_J.append(path_jac)
            if self.keep_dense:
                self._dense[i] = (J_start, self._steps)
            x = y[:nx]
            Phi = None if leading else y[nx:nx + nx * nx].reshape((nx, nx), order="F")
            Psi = y[y.size - nx * nu:].reshape((nx, nu), order="F")
            J = J.copy() if leading else Phi @ J
            J[:, n + i * nu:n + (i + 1) * nu] += Psi
            J[:, i] += sysm.f(x, taus[i])      # d x_end / d xi_i = F(x_end, tau^i)
            self.trace.append((x.copy(), Phi))
            if i in self.checkpoints:
                inner.append(x.copy())
                inner_J.append(J.copy())
            if i < n - 1 and (variable or self.ramp > 0.0):
                k_S = self.nz - self.n_ramps + i + 1 if variable else None
                ramp = _Ramp(taus[i], taus[i + 1], S[i + 1 if variable else i], i, i + 1,
                             k_S)
                x, J = self._ramp(x, J, ramp, path, path_J)
        at = np.array(inner).reshape(len(inner), nx)
        at_J = np.array(inner_J).reshape(len(inner), nx, self.nz)
        if self.path is None:
            return ShootingValue(x, J, np.zeros(0), np.zeros((0, self.nz)), at, at_J)
        return ShootingValue(x, J, np.concatenate(path), np.vstack(path_J), at, at_J)

    def _ramp(self, x, J, ramp: _Ramp, path: list, path_J: list):
        """Integrate one ramp (:class:`_Ramp`) and carry the state and its Jacobian over
        it; its path samples are appended to ``path`` and ``path_J``. With S an unknown,
        d x_end / d S = F(x_end, ub) - Psi_b (ub - ua) / S: the end moves, and the slope
        changes (docs/methods.md, "Thruster rate limits").
        """
        ua, ub, S, a, b, k_S = ramp
        sysm = self.system
        nx, nu, n = sysm.nx, sysm.nu, self.n_arcs
        if S <= 1e-12:  # no ramp: the limit S -> 0 of the derivative is F at the mean
            if k_S is not None:
                J[:, k_S] += sysm.f(x, 0.5 * (np.asarray(ua) + np.asarray(ub)))
            if self.path is not None:
                zeros = np.repeat(x[self._samples.components][None], self.path.samples, axis=0)
                path.append(zeros.ravel())
                path_J.append(np.vstack([J[self._samples.components]] * self.path.samples))
            return x, J
        eye = np.eye(nx).ravel(order="F")
        y0 = np.concatenate([x, eye, np.zeros(2 * nx * nu)])
        q = np.concatenate([np.asarray(ua, float), np.asarray(ub, float), [1.0 / S]])
        if self.path is None:
            y = self._integrate(sysm.integrate_ramp, q, y0, S)
        else:
            s = self._samples.fractions
            y, ys = self._integrate(sysm.integrate_ramp, q, y0, S, at=s * S)
            path_value, path_jac = self._ramp_rows(ys, J, s, ramp)
            path.append(path_value)
            path_J.append(path_jac)
        x = y[:nx]
        k = nx + nx * nx
        Phi = y[nx:k].reshape((nx, nx), order="F")
        Psia = y[k:k + nx * nu].reshape((nx, nu), order="F")
        Psib = y[k + nx * nu:].reshape((nx, nu), order="F")
        J = Phi @ J
        if a is not None:
            J[:, n + a * nu:n + (a + 1) * nu] += Psia
        J[:, n + b * nu:n + (b + 1) * nu] += Psib
        if k_S is not None:
            J[:, k_S] += sysm.f(x, ub) - Psib @ (np.asarray(ub) - np.asarray(ua)) / S
        return x, J

    def _ramp_rows(self, ys, J_start, s, ramp: _Ramp):
        """Values and Jacobian rows of the path samples of a ramp from the dense states
        ys (M, nx + nx^2 + 2 nx nu) at t = s S: Phi J_start + Psi_a on thrust a + Psi_b
        on thrust b (+ s F - Psi_b (ub - ua) / S on S when it is an unknown).
        """
        ua, ub, S, a, b, k_S = ramp
        sysm = self.system
        nx, nu, n = sysm.nx, sysm.nu, self.n_arcs
        comps = self._samples.components
        k = nx + nx * nx
        values, rows = [], []
        for m in range(ys.shape[0]):
            Phi = ys[m, nx:k].reshape((nx, nx), order="F")
            Psia = ys[m, k:k + nx * nu].reshape((nx, nu), order="F")
            Psib = ys[m, k + nx * nu:].reshape((nx, nu), order="F")
            Jm = Phi @ J_start
            if a is not None:
                Jm[:, n + a * nu:n + (a + 1) * nu] += Psia
            Jm[:, n + b * nu:n + (b + 1) * nu] += Psib
            if k_S is not None:
                u_m = np.asarray(ua) + s[m] * (np.asarray(ub) - np.asarray(ua))
                Jm[:, k_S] += (s[m] * sysm.f(ys[m, :nx], u_m)
                               - Psib @ (np.asarray(ub) - np.asarray(ua)) / S)
            values.append(ys[m, :nx][comps])
            rows.append(Jm[comps])
        return np.concatenate(values), np.vstack(rows)

    def _transition_columns(self, n_y: int) -> int:
        """The columns of Phi in a constant arc's variational state of n_y components:
        nx, or 0 on a leading arc (integrated without Phi, :meth:`_evaluate`).
        """
        nx, nu = self.system.nx, self.system.nu
        return 0 if n_y == nx + nx * nu else nx

    def _path_rows(self, ys, s, J_start, i, tau):
        """Values and Jacobian rows of the path samples of constant arc i from the dense
        states ys (M, 12 + 144 + 72, or 12 + 72 on a leading arc) at t = s xi_i (module
        docstring).
        """
        sysm = self.system
        nx, nu, n = sysm.nx, sysm.nu, self.n_arcs
        comps = self._samples.components
        k = self._transition_columns(ys.shape[1])   # 0: no Phi, J_start is zero
        values, rows = [], []
        for m in range(len(s)):
            x_m = ys[m, :nx]
            Psi = ys[m, nx + k * nx:].reshape((nx, nu), order="F")
            if k:
                Phi = ys[m, nx:nx + nx * nx].reshape((nx, nx), order="F")
                Jm = Phi @ J_start
            else:
                Jm = np.zeros_like(J_start)
            Jm[:, n + i * nu:n + (i + 1) * nu] += Psi
            Jm[:, i] += s[m] * sysm.f(x_m, tau)
            values.append(x_m[comps])
            rows.append(Jm[comps])
        return np.concatenate(values), np.vstack(rows)

    # -- the exact Hessian ---------------------------------------------------------------
    #: Gauss-Legendre nodes per piece of the Hessian's quadrature (a piece is one DOP853
    #: step, cut at the path samples): order 10, above the integrator's 8.
    QUADRATURE_NODES = 5

    def lagrangian_hessian(self, z, w_final, w_path=None, w_inner=None, inner_hess=None):
        """The exact Hessian of a weighted sum of what the shooting returns,
        phi(z) = w_final . x(t_f) + w_path . path + sum_q r_q(x_q), r_q a function of
        the state x_q at checkpoint q with gradient ``w_inner[q]`` and second derivative
        ``inner_hess[q]`` there, by the forward-over-adjoint formula (docs/methods.md,
        "Continuation, dominated starts and the Hessian")

            d2 phi / dz2 = sum_i int_0^xi_i [S; e; E]^T M_i [S; e; E] dt
                           + sum_q J_q^T inner_hess[q] J_q,

        S = dx/dz along arc i (its Phi J_i, Psi and (t / xi_i) f columns), e and E the
        selectors of xi_i and tau^i, M_i the second derivatives of (1 / xi_i) xi_i
        lambda^T f(x, tau^i) in (x, xi_i, tau^i): lambda^T f's Hessian in (x, tau) and
        f_x^T lambda / xi_i, f_u^T lambda / xi_i against xi_i; lambda is the adjoint,
        lambda' = -f_x^T lambda backward from the weights, jumping by them where a
        weighted state is taken (path samples, checkpoints). Constant arcs only (no
        ramps).

        Parameters
        ----------
        z : ndarray, shape (nz,)
        w_final : ndarray, shape (nx,)
        w_path : ndarray, shape (n_path,), optional
        w_inner : sequence of ndarray (nx,), optional
            One per checkpoint.
        inner_hess : sequence of ndarray (nx, nx) or None, optional

        Returns
        -------
        ndarray, shape (nz, nz)
        """
        if self.initial is not None or self.ramp > 0.0:
            raise NotImplementedError("the exact Hessian of ramps is not implemented")
        sysm = self.system
        n = self.n_arcs
        keep, self.keep_dense = self.keep_dense, True
        try:
            if self._key != np.asarray(z, float).tobytes() or not self._dense:
                self._key = None
            value = self.evaluate(z)
        finally:
            self.keep_dense = keep
        xi, taus = self.split(z)
        H = np.zeros((self.nz, self.nz))
        comps = self._samples.components if self.path is not None else np.zeros(0, int)
        M = self.path.samples if self.path is not None else 0
        w_path = (np.zeros(n * M * len(comps)) if w_path is None
                  else np.asarray(w_path, float)).reshape(n, M, len(comps)) if M else None
        ctx = _HessianTerms(sysm.second_order(), M,
                            *np.polynomial.legendre.leggauss(self.QUADRATURE_NODES))
        inner_at = {a: q for q, a in enumerate(self.checkpoints)}
        lam_end = np.asarray(w_final, float).copy()       # lambda at the end of arc i
        for i in reversed(range(n)):
            if i in inner_at and w_inner is not None:     # a checkpoint after arc i
                lam_end = lam_end + np.asarray(w_inner[inner_at[i]], float)
            J_i, steps = self._dense.get(i, (None, None))
            arc = _HessianArc(i, float(xi[i]), taus[i], J_i, steps)
            if arc.duration <= 0.0 or steps is None or not steps.count:
                self._short_arc_terms(H, ctx, arc, lam_end)
                continue
            lam_end = self._arc_terms(H, ctx, arc, lam_end,
                                      w_path[i] if w_path is not None else None)
        if inner_hess is not None:
            for q, Hq in enumerate(inner_hess):
                if Hq is not None:
                    Jq = value.interior_jacobian[q]
                    H += Jq.T @ Hq @ Jq
        return 0.5 * (H + H.T)

    def _short_arc_terms(self, H: np.ndarray, ctx: _HessianTerms, arc: _HessianArc,
                         lam_end: np.ndarray) -> None:
        """The limit xi -> 0 of an arc's terms: only the xi cross terms stay."""
        nx, nu, n = self.system.nx, self.system.nu, self.n_arcs
        i = arc.number
        x_i = self.trace[i][0]
        g = ctx.curvature(x_i, arc.thrust, lam_end)[(nx + nu) ** 2:]
        S = arc.J_start.copy()
        row = g[:nx] @ S
        row[n + i * nu:n + (i + 1) * nu] += g[nx:]
        H[i] += row
        H[:, i] += row

    def _arc_terms(self, H: np.ndarray, ctx: _HessianTerms, arc: _HessianArc,
                   lam_end: np.ndarray, w_samples) -> np.ndarray:
        """Add one constant arc's terms to H (the quadrature of
        :meth:`lagrangian_hessian`'s integral on every forward step, cut at the path
        samples); returns lambda at the arc's start.
        """
        sysm = self.system
        nx, nu, n = sysm.nx, sysm.nu, self.n_arcs
        nw = nx + nu
        i, d, u, J_i, steps = arc.number, arc.duration, arc.thrust, arc.J_start, arc.steps
        jumps = (self._samples.fractions * d) if ctx.samples else np.zeros(0)
        # quadrature on every forward step, cut at the path samples
        edges = np.unique(np.concatenate([[0.0, d], steps.t_old, jumps]))
        edges = edges[(edges >= 0.0) & (edges <= d)]
        a_, b_ = edges[:-1], edges[1:]
        nonempty = b_ > a_
        a_, b_ = a_[nonempty], b_[nonempty]
        gl_s, gl_w = ctx.nodes, ctx.weights
        ts = (0.5 * (a_ + b_)[:, None] + 0.5 * (b_ - a_)[:, None] * gl_s[None]).ravel()
        wq = (0.5 * (b_ - a_)[:, None] * gl_w[None]).ravel()
        ys = steps.at(ts)                                      # (n_y, Q)
        Q = len(ts)
        # a leading arc (J_i = 0) was integrated without Phi: no Phi columns
        k = self._transition_columns(ys.shape[0])
        Phi = ys[nx:nx + k * nx].T.reshape(Q, nx, k, order="F")     # (Q, nx, k)
        ls, lam_start = self._adjoint(steps, u, lam_end, a_, b_, ts, jumps, w_samples)
        Psi = ys[nx + k * nx:].T.reshape(Q, nx, nu, order="F")
        f_q = sysm.f_many(ys[:nx], u)                                # (nx, Q)
        own = slice(n + i * nu, n + (i + 1) * nu)
        # S(t) = A(t) B on the arc: A = [Phi, Psi, (t / xi_i) f] (nx, r), and
        # B = [J_i; E_own; e_i] (r, nz) fixed, r = k + nu + 1; the quadrature
        # runs in A's r columns and B multiplies its sums once per arc
        A = np.concatenate([Phi, Psi, ((ts / d)[:, None] * f_q.T)[:, :, None]],
                           axis=2)                                   # (Q, nx, r)
        r = k + nu + 1
        B = np.zeros((r, self.nz))
        if k:
            B[:k] = J_i
        B[k:k + nu, own] = np.eye(nu)
        B[k + nu, i] = 1.0
        out = sysm.curvature_many(ys[:nx], u, ls)                    # (nw*nw+nw, Q)
        Hw = out[:nw * nw].T.reshape(Q, nw, nw, order="F")
        g = out[nw * nw:].T                                          # (Q, nw)
        # [S; e_xi; E_u]^T M [S; e_xi; E_u] with M's blocks (the docstring)
        Hxx, Hxu, Huu = Hw[:, :nx, :nx], Hw[:, :nx, nx:], Hw[:, nx:, nx:]
        # the sums over the nodes q and the state components a as matrix products
        # of (Q nx)-row blocks
        A2 = A.reshape(Q * nx, r)                                     # (Q nx, r)
        w3 = wq[:, None, None]
        H += B.T @ (A2.T @ (w3 * (Hxx @ A)).reshape(Q * nx, r)) @ B
        cross = B.T @ (A2.T @ (w3 * Hxu).reshape(Q * nx, nu))          # (nz, nu)
        H[:, own] += cross
        H[own, :] += cross.T
        H[own, own] += np.tensordot(wq, Huu, axes=1)
        gx = ((wq[:, None] * g[:, :nx]).reshape(-1) @ A2) @ B / d      # (nz,)
        gu = (wq @ g[:, nx:]) / d                                       # (nu,)
        H[i, :] += gx
        H[:, i] += gx
        H[i, own] += gu
        H[own, i] += gu
        return lam_start

    def _adjoint(self, steps, u, lam_end, lo, hi, ts, jumps_t, w_samples):
        """The adjoint lambda' = -f_x^T lambda of one constant arc (``steps``, its
        :class:`auvplan.numerics.dop853.Steps`), backward from lambda_end over the
        quadrature's pieces
        [lo_k, hi_k] (forward steps cut at the path samples), each piece a DOP853
        integration on its forward step's interpolant of x, all in one call
        (:meth:`auvplan.numerics.dop853._Dop853Compiled.chain`), jumping by a sample's weights
        where one is crossed.

        Returns
        -------
        ls : ndarray, shape (nx, len(ts))
            lambda at the quadrature nodes ts (G per piece, piece by piece).
        lam_start : ndarray, shape (nx,)
            lambda at the arc's start.
        """
        sysm = self.system
        nx = sysm.nx
        sysm.second_order()
        K = len(lo)
        G = len(ts) // max(K, 1)
        step = steps.containing(lo)
        # each piece's parameters (u, t_hi, t_old, h, x_old, F column-major), backward
        P = np.hstack([np.tile(u, (K, 1)), hi[:, None], steps.t_old[step, None],
                       steps.h[step, None], steps.y_old[step, :nx],
                       steps.F[step, :, :nx].reshape(K, -1)])[::-1]
        nodes = ts.reshape(K, G)
        at = (hi[:, None] - nodes)[::-1, ::-1]                          # increasing
        jumps = None
        if len(jumps_at := np.asarray(jumps_t, float)):
            jumps = np.zeros((K, nx))
            m = np.searchsorted(jumps_at, hi)                           # crossing t_m
            hit = (m < len(jumps_at)) & (jumps_at[np.minimum(m, len(jumps_at) - 1)] == hi)
            comps = self._samples.components
            for k in np.flatnonzero(hit):
                jumps[k, comps] = w_samples[m[k]]
            jumps = jumps[::-1]
        lam, y_at = sysm.integrate_adjoint.chain(
            P, (hi - lo)[::-1], jumps, lam_end, ADJOINT_RTOL, ADJOINT_RTOL, 1e-3, at)
        ls = y_at[::-1, ::-1].reshape(K * G, nx).T
        return ls, lam

    # -- re-integration ----------------------------------------------------------------
    def segments(self, z):
        """The control as segments (start, duration, tau_start, tau_end)."""
        xi, taus = self.split(z)
        S = self.ramps(z)
        out, t = [], 0.0
        if self.initial is not None:
            out.append((t, float(S[0]), self.initial, taus[0]))
            t += S[0]
            S = S[1:]
        for i in range(self.n_arcs):
            out.append((t, float(xi[i]), taus[i], taus[i]))
            t += xi[i]
            if len(S) and i < self.n_arcs - 1:
                out.append((t, float(S[i]), taus[i], taus[i + 1]))
                t += S[i]
        return out

    def simulate(self, z, points_per_segment: int = 60):
        """Integrate the state alone (the system's numeric ``rhs``) along the arcs.

        Independent of the sensitivity integration: this is the re-integration that
        measures the terminal error of a plan.

        Returns
        -------
        t : ndarray, shape (K,)
        x : ndarray, shape (K, nx)
        u : ndarray, shape (K, nu)
            The control at each sample time. A junction time appears twice, with the
            control before and after it, so that jumps plot as jumps.
        """
        segments = [(dur, ua, ub) for _, dur, ua, ub in self.segments(z)]
        flight = fly_segments(self.system.rhs, segments, self.x0, self.rtol, self.atol,
                              samples=points_per_segment)
        if flight is None:
            raise InvalidPoint("re-integration failed")
        return flight.time, flight.state, flight.control


def pitch_domain(margin: float = 1e-2) -> Domain:
    """Valid domain of the Euler-angle kinematics: |theta| < pi/2 - margin."""
    return Domain(4, math.pi / 2 - margin)
