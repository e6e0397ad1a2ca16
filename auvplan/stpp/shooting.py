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
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import DOP853


#: atol of the sensitivity components, relative to the state's atol.
SENSITIVITY_ATOL_FACTOR = 1e4


class InvalidPoint(Exception):
    """The state left the model's valid domain (or became non-finite) on an arc."""


class ArcSystem:
    """x' = F(x, u) and its variational equations, compiled once with CasADi.

    Parameters
    ----------
    F : casadi.Function
        ``F(x[nx], u[nu]) -> x_dot[nx]``.
    rhs : callable, optional
        Numeric ``rhs(x, u) -> x_dot`` (numpy); used for the independent
        re-integration. Defaults to ``F``.
    domain : callable, optional
        ``domain(x) -> float``, positive inside the valid domain; an arc stops (and
        the point is invalid) where it crosses zero.
    """

    def __init__(self, F, rhs=None, domain=None):
        import casadi as ca

        nx, nu = F.size1_in(0), F.size1_in(1)
        self.nx, self.nu, self.F = nx, nu, F
        x = ca.SX.sym("x", nx)
        u = ca.SX.sym("u", nu)
        ua = ca.SX.sym("ua", nu)
        s = ca.SX.sym("s")
        Phi = ca.SX.sym("Phi", nx, nx)
        Psi = ca.SX.sym("Psi", nx, nu)
        Psib = ca.SX.sym("Psib", nx, nu)
        f = F(x, u)
        A = ca.jacobian(f, x)
        B = ca.jacobian(f, u)
        y = ca.vertcat(x, ca.vec(Phi), ca.vec(Psi))
        # outputs densified: the compiled kernels write dense vectors
        self._arc = ca.Function("arc", [y, u], [ca.densify(ca.vertcat(
            f, ca.vec(A @ Phi), ca.vec(A @ Psi + B)))])
        # ramp: u(s) = ua + s (u - ua), here u plays tau^{i+1}
        ur = ua + s * (u - ua)
        fr = F(x, ur)
        Ar = ca.jacobian(fr, x)
        Br = ca.substitute(ca.jacobian(f, u), u, ur)
        yr = ca.vertcat(x, ca.vec(Phi), ca.vec(Psi), ca.vec(Psib))
        self._ramp = ca.Function("ramp", [yr, ua, u, s], [ca.densify(ca.vertcat(
            fr, ca.vec(Ar @ Phi), ca.vec(Ar @ Psi + (1 - s) * Br),
            ca.vec(Ar @ Psib + s * Br)))])
        self._f = ca.Function("f", [x, u], [f])
        from ..kernels import fast_function

        self._arc_call = fast_function(self._arc)
        self._ramp_call = fast_function(self._ramp)
        self.rhs = rhs or (lambda xx, uu: np.asarray(self._f(xx, uu)).ravel())
        self.domain = domain

    def f(self, x, u) -> np.ndarray:
        return np.asarray(self._f(x, u)).ravel()

    def arc_rhs(self, u):
        """fun(t, y) of a constant arc: y = (x, vec Phi, vec Psi)."""
        return self._arc_call.bind(np.asarray(u, float))

    def ramp_rhs(self, ua, ub, S):
        """fun(t, y) of a ramp of duration S: y = (x, vec Phi, vec Psi_a, vec Psi_b)."""
        ua, ub = np.asarray(ua, float), np.asarray(ub, float)
        call = self._ramp_call
        return lambda t, y: call(y, ua, ub, np.array([t / S]))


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
    """

    def __init__(self, system: ArcSystem, x0, switches: int, ramp: float = 0.0,
                 rtol: float = 1e-11, atol: float = 1e-12):
        self.system, self.x0 = system, np.asarray(x0, float)
        self.p, self.ramp, self.rtol, self.atol = int(switches), float(ramp), rtol, atol
        self.n_arcs = self.p + 1
        self.nz = self.n_arcs * (1 + system.nu)
        self._key = None
        self._value = None
        self.integrations = 0

    # -- decision vector -----------------------------------------------------------
    def split(self, z):
        """(durations (p+1,), thrusts (p+1, nu)) from z."""
        z = np.asarray(z, float)
        return z[: self.n_arcs], z[self.n_arcs:].reshape(self.n_arcs, self.system.nu)

    def join(self, durations, thrusts) -> np.ndarray:
        return np.concatenate([np.asarray(durations, float).ravel(),
                               np.asarray(thrusts, float).ravel()])

    def final_time(self, z) -> float:
        return float(np.sum(self.split(z)[0]) + self.p * self.ramp)

    # -- integration -----------------------------------------------------------------
    def _integrate(self, fun, y0, duration):
        if duration <= 0.0:
            return y0
        # step control led by the state: the sensitivities ride on the same steps with
        # an absolute tolerance SENSITIVITY_ATOL_FACTOR times looser (measured with the
        # defaults: 40 instead of 55 steps on a 5.5 s arc, state and sensitivities
        # still within 3e-12 of an rtol 1e-13 run)
        atol = np.full(y0.size, self.atol * SENSITIVITY_ATOL_FACTOR)
        atol[: self.system.nx] = self.atol
        # SciPy's DOP853 stepped directly (what solve_ivp does without its event,
        # dense-output and bookkeeping layers): the domain is checked after every step,
        # and an arc that leaves it makes the point invalid (where it left does not
        # matter)
        solver = DOP853(fun, 0.0, y0, duration, rtol=self.rtol, atol=atol)
        domain = self.system.domain
        while solver.status == "running":
            message = solver.step()
            if solver.status == "failed":
                raise InvalidPoint(f"integration failed: {message}")
            if domain is not None and domain(solver.y) <= 0.0:
                raise InvalidPoint("the state left the model's valid domain")
        y = solver.y
        if not np.all(np.isfinite(y)):
            raise InvalidPoint("integration failed: a non-finite state")
        return y

    def evaluate(self, z):
        """Final state and its Jacobian at z (cached).

        Returns
        -------
        xf : ndarray, shape (nx,)
        J : ndarray, shape (nx, nz)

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
        self.integrations += 1
        self.trace = []  # (state at the end, transition matrix) of each constant arc
        x = self.x0.copy()
        J = np.zeros((nx, self.nz))
        eye = np.eye(nx).ravel(order="F")
        for i in range(n):
            # constant arc i
            y0 = np.concatenate([x, eye, np.zeros(nx * nu)])
            y = self._integrate(sysm.arc_rhs(taus[i]), y0, xi[i])
            x = y[:nx]
            Phi = y[nx:nx + nx * nx].reshape((nx, nx), order="F")
            Psi = y[nx + nx * nx:].reshape((nx, nu), order="F")
            J = Phi @ J
            J[:, n + i * nu:n + (i + 1) * nu] += Psi
            J[:, i] += sysm.f(x, taus[i])      # d x_end / d xi_i = F(x_end, tau^i)
            self.trace.append((x.copy(), Phi))
            if self.ramp > 0.0 and i < n - 1:
                y0 = np.concatenate([x, eye, np.zeros(2 * nx * nu)])
                y = self._integrate(sysm.ramp_rhs(taus[i], taus[i + 1], self.ramp), y0,
                                    self.ramp)
                x = y[:nx]
                k = nx + nx * nx
                Phi = y[nx:k].reshape((nx, nx), order="F")
                Psia = y[k:k + nx * nu].reshape((nx, nu), order="F")
                Psib = y[k + nx * nu:].reshape((nx, nu), order="F")
                J = Phi @ J
                J[:, n + i * nu:n + (i + 1) * nu] += Psia
                J[:, n + (i + 1) * nu:n + (i + 2) * nu] += Psib
        return x, J

    # -- re-integration ----------------------------------------------------------------
    def segments(self, z):
        """The control as segments (start, duration, tau_start, tau_end)."""
        xi, taus = self.split(z)
        out, t = [], 0.0
        for i in range(self.n_arcs):
            out.append((t, float(xi[i]), taus[i], taus[i]))
            t += xi[i]
            if self.ramp > 0.0 and i < self.n_arcs - 1:
                out.append((t, self.ramp, taus[i], taus[i + 1]))
                t += self.ramp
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
        from ..verify import fly_segments

        segments = [(dur, ua, ub) for _, dur, ua, ub in self.segments(z)]
        flight = fly_segments(self.system.rhs, segments, self.x0, self.rtol, self.atol,
                              samples=points_per_segment)
        if flight is None:
            raise InvalidPoint("re-integration failed")
        return flight.time, flight.state, flight.control


def pitch_domain(margin: float = 1e-2):
    """Valid domain of the Euler-angle kinematics: |theta| < pi/2 - margin."""
    limit = math.pi / 2 - margin

    def domain(y):
        return limit - abs(y[4])

    return domain
