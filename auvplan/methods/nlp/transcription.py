r"""Heun's transcription of the time-optimal problem as a Pyomo model (docs/model.md section 5).

Grid t_k = k h, h = T/N, k = 0..N; unknowns chi_k (k = 0..N), tau_k held constant on
interval k (k = 0..N-1) and T. The defects of the explicit trapezoid rule

.. math::

    k_1 = F(\chi_k, \tau_k), \quad k_2 = F(\chi_k + h k_1, \tau_k), \quad
    \chi_{k+1} - \chi_k - \tfrac{h}{2}(k_1 + k_2) = 0,

with F = f + G tau from :mod:`auvplan.model.vehicle`. The objective is T, plus, when
``smoothing`` (rho, s) is positive, the thrust-effort term of docs/model.md
section 5,

.. math::

    J = T + \rho \frac{1}{N} \sum_{k=0}^{N-1} \sum_j \big((\tau_{k,j} - c_j) / r_j\big)^2,
    \quad r_j = \tau_{\max,j} - \tau_{\min,j}, \quad c_j = \mathrm{clip}(0, \tau_{\min,j},
    \tau_{\max,j}),

which selects the smooth control among the near-equivalent chattering ones on singular
arcs (:class:`Effort`); each term involves one interval's thrust only. ``k1`` and the
predictor state are named ``Expression`` components, so the NL writer emits each once
as a defined variable instead of copying it into every constraint that uses it.

The boundary states are variables with equal lower and upper bounds rather than fixed
variables: Pyomo 6.10's NL writer mis-writes the coefficient of a named expression that
fixing turns linear (measured: one defect of the first interval off by 3e-3), while
Ipopt's ``fixed_variable_treatment`` removes lb = ub variables exactly.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pyomo.core as pe  # the modelling layer; the backends that write or solve

#                           a full model import pyomo.environ (docs/performance.md)
from auvplan.model.legs import junction_nodes, leg_nodes, leg_of_interval  # noqa: F401 (the legs' grid)
from auvplan.model.problem import Problem

#: Lower bound on the final time, s (keeps h = T/N away from zero).
T_MIN = 1e-3


class Effort(NamedTuple):
    """The smoothing term's measure of a control (docs/model.md section 5),

    E(tau) = (1/N) sum_k sum_j ((tau_k,j - c_j) / r_j)^2,

    the mean over the grid's intervals of the squared thrust, each component measured
    from the thrust nearest zero it may take (c_j) in its range (r_j). Each term
    involves one interval's thrust, so its Hessian is diagonal.

    Attributes
    ----------
    centre : ndarray, shape (n_u,)
        c_j = clip(0, tau_min,j, tau_max,j), N or N m.
    scale : ndarray, shape (n_u,)
        r_j = tau_max,j - tau_min,j (1 where the range is empty), N or N m.
    """

    centre: np.ndarray
    scale: np.ndarray

    @classmethod
    def of(cls, problem) -> "Effort":
        """The effort term of a problem (its thrust ranges)."""
        lo, hi = (np.asarray(b, float) for b in (problem.tau_min, problem.tau_max))
        r = hi - lo
        return cls(np.clip(0.0, lo, hi), np.where(r > 0, r, 1.0))

    def value(self, tau) -> float:
        """E of a control (N, n_u)."""
        d = (np.asarray(tau, float) - self.centre) / self.scale
        return float(np.sum(d * d)) / len(d)

    def gradient(self, tau) -> np.ndarray:
        """dE/dtau, shape (N, n_u)."""
        tau = np.asarray(tau, float)
        return 2.0 * (tau - self.centre) / (self.scale ** 2 * len(tau))

    def curvature(self, N: int) -> np.ndarray:
        """d2E/dtau_k,j^2, the same on every interval, shape (n_u,)."""
        return 2.0 / (self.scale ** 2 * N)


def grid_times(durations, nodes) -> np.ndarray:
    """t_k of the legs' grids, shape (N + 1,): leg l has N_l steps of T_l / N_l."""
    durations = np.atleast_1d(np.asarray(durations, float))
    h = (durations / np.asarray(nodes, float))[leg_of_interval(nodes)]
    return np.concatenate([[0.0], np.cumsum(h)])


def build_model(problem: Problem, N, smoothing: float = 0.0,
                dynamics: bool = True) -> pe.ConcreteModel:
    """Build the Heun NLP on N intervals (per leg, for a problem with waypoints).

    Leg l has its own free duration T_l and N_l steps h_l = T_l / N_l; the legs share
    their end nodes, so the state (and a lagged thrust) is continuous at the
    junctions, where the waypoints hold (docs/methods.md, "Waypoints"): the components
    a waypoint gives as lb = ub bounds, a ``within`` as the row
    sum_i (chi_i - w_i)^2 <= r^2 over its position components.

    Parameters
    ----------
    problem : Problem
    N : int or sequence of int
        Number of grid intervals (N + 1 grid points); one per leg with waypoints.
    smoothing : float
        rho, s: weight of the thrust-effort term of the objective (0: J = T).
    dynamics : bool
        False: the variables, their bounds and the waypoints' rows alone, without the
        defects, the objective's terms and the other rows (what the ``casadi-map``
        backend reads once it holds the step's kernels).

    Returns
    -------
    pyomo.environ.ConcreteModel
        Components ``T[l]``, ``chi[k, i]``, ``tau[k, j]``, ``k1[k, i]``,
        ``pred[k, i]``, ``defect[k, i]``, ``near[w]``, the mutable parameters
        ``theta[i]`` (the vehicle's numbers, docs/model.md section 2c) and the objective
        ``final_time``; ``m.N`` holds N, ``m.nodes`` the per-leg counts,
        ``m.smoothing`` rho. Values are unset; see :func:`initialise`.
    """
    nodes = leg_nodes(problem, N)
    if sum(nodes) < 2:
        raise ValueError("N must be at least 2")
    # the components in the order of the NL file's rows and columns
    m = _variables(problem, nodes)
    _waypoints(m, problem, nodes)
    _total_time(m, problem)
    if not dynamics:
        return m
    h = _dynamics(m, problem, nodes)
    m.smoothing = float(smoothing)
    objective = _objective(m, problem, h, smoothing)
    _rate_limits(m, problem, h)
    _clearance(m, problem)
    m.final_time = pe.Objective(expr=objective, sense=pe.minimize)
    m.dual = pe.Suffix(direction=pe.Suffix.IMPORT_EXPORT)
    m.bound_dual = pe.Suffix(direction=pe.Suffix.LOCAL)  # ipopt z_U - z_L per variable
    return m


def _variables(problem: Problem, nodes: tuple[int, ...]) -> pe.ConcreteModel:
    """The model with its sets and variables T[l], chi[k, i], tau[k, j]: the thrust
    bounds, the state limits on every interior node and the boundary states as
    bounds.
    """
    N, legs = sum(nodes), len(nodes)
    m = pe.ConcreteModel(name=f"heun_N{N}")
    m.N, m.nodes = N, nodes
    m.problem = problem
    m.K = pe.RangeSet(0, N)
    m.Kint = pe.RangeSet(0, N - 1)
    m.Legs = pe.RangeSet(0, legs - 1)
    nx, nu = len(problem.chi0), len(problem.tau_min)
    m.nx, m.nu = nx, nu
    m.I = pe.RangeSet(0, nx - 1)
    m.J = pe.RangeSet(0, nu - 1)
    lo, hi = problem.tau_min, problem.tau_max
    T_lo, T_hi = problem.final_time_bounds
    if legs > 1:   # the total over the legs is the row total_time (_total_time)
        T_lo, T_hi = -np.inf, np.inf
    T_lb = max(T_MIN, float(T_lo)) if np.isfinite(T_lo) else T_MIN
    T_ub = float(T_hi) if np.isfinite(T_hi) else None
    m.T = pe.Var(m.Legs, bounds=(T_lb, T_ub),
                 initialize=min(max(1.0, T_lb), T_ub or np.inf))
    m.chi = pe.Var(m.K, m.I, initialize=0.0)
    m.tau = pe.Var(m.Kint, m.J, bounds=lambda m, k, j: (float(lo[j]), float(hi[j])),
                   initialize=0.0)
    # state limits on every interior node (docs/model.md section 4)
    lo_x, hi_x = problem.chi_min, problem.chi_max
    for i in range(nx):
        lo_i = float(lo_x[i]) if np.isfinite(lo_x[i]) else None
        hi_i = float(hi_x[i]) if np.isfinite(hi_x[i]) else None
        if lo_i is not None or hi_i is not None:
            for k in range(1, N):
                m.chi[k, i].setlb(lo_i)
                m.chi[k, i].setub(hi_i)
    for i in range(nx):  # boundary conditions as lb = ub (see module docstring)
        m.chi[0, i].setlb(float(problem.chi0[i]))
        m.chi[0, i].setub(float(problem.chi0[i]))
    for i in range(len(problem.chiT)):  # a lagged thrust is free at the end
        m.chi[N, i].setlb(float(problem.chiT[i]))
        m.chi[N, i].setub(float(problem.chiT[i]))
    return m


def _total_time(m: pe.ConcreteModel, problem: Problem) -> None:
    """With waypoints, the final-time bounds on the legs' sum: T_lo <= sum_l T_l <= T_hi
    (the row ``total_time``; one leg's bounds are those of its T).
    """
    lo, hi = problem.final_time_bounds
    if len(m.nodes) == 1 or not (np.isfinite(lo) or np.isfinite(hi)):
        return
    m.total_time = pe.Constraint(expr=pe.inequality(
        float(lo) if np.isfinite(lo) else None, sum(m.T[l] for l in m.Legs),
        float(hi) if np.isfinite(hi) else None))


def _waypoints(m: pe.ConcreteModel, problem: Problem, nodes: tuple[int, ...]) -> None:
    """The waypoints at the legs' inner ends (docs/methods.md, "Waypoints"): the
    components given as bounds, a ``within`` as the row ``near[w]``.
    """
    ends = junction_nodes(nodes)
    waypoints = tuple(problem.waypoints)
    for w, k in zip(waypoints, ends[1:-1]):
        for i in w.equal:
            m.chi[k, i].setlb(float(w.state[i]))
            m.chi[k, i].setub(float(w.state[i]))
    near = [q for q, w in enumerate(waypoints) if len(w.near)]
    if near:
        m.near = pe.Constraint(near, rule=lambda m, q: sum(
            (m.chi[int(ends[q + 1]), int(i)] - float(waypoints[q].state[i])) ** 2
            for i in waypoints[q].near) <= float(waypoints[q].within) ** 2)


def _dynamics(m: pe.ConcreteModel, problem: Problem, nodes: tuple[int, ...]) -> list:
    """Heun's defects ``defect[k, i]`` (docs/model.md section 5), with the parameters
    1/N_l and theta; returns the steps h_k as expressions.
    """
    N, nx, nu = m.N, m.nx, m.nu
    # h_l = T_l / N_l with 1/N_l a mutable parameter: the step is then the same
    # expression on every grid (the casadi-map backend compiles it once for all N)
    m.inv_N = pe.Param(m.Legs, initialize=lambda m, l: 1.0 / nodes[l], mutable=True)
    leg = leg_of_interval(nodes)
    h = [m.T[int(l)] * m.inv_N[int(l)] for l in leg]
    # the vehicle's numbers theta as mutable parameters (docs/model.md section 2c): the
    # step's expression is then the same for every vehicle of the model's structure,
    # and the casadi-map backend's kernels take theta as an input
    # (a model without them, auvplan.model.dynamics, keeps its numbers as constants)
    theta = problem.model.parameters
    m.Theta = pe.RangeSet(0, len(theta) - 1)
    m.theta = pe.Param(m.Theta, initialize=lambda m, i: float(theta[i]), mutable=True)
    rhs = (problem.model.parametric([m.theta[i] for i in range(len(theta))]).rhs
           if len(theta) else problem.rhs)
    # k1 and the predictor chi_k + h k1 are named expressions: defined variables of the
    # NL file, and one node each in the expression tree the mapped backend reads
    m.k1 = pe.Expression(m.Kint, m.I)
    m.pred = pe.Expression(m.Kint, m.I)
    m.defect = pe.Constraint(m.Kint, m.I)
    for k in range(N):
        tau_k = [m.tau[k, j] for j in range(nu)]
        k1 = rhs([m.chi[k, i] for i in range(nx)], tau_k)
        for i in range(nx):
            m.k1[k, i] = k1[i]
            m.pred[k, i] = m.chi[k, i] + h[k] * m.k1[k, i]          # chi_k + h k1
        k2 = rhs([m.pred[k, i] for i in range(nx)], tau_k)
        for i in range(nx):
            m.defect[k, i] = (m.chi[k + 1, i] - m.chi[k, i]
                              - (h[k] / 2) * (m.k1[k, i] + k2[i]) == 0)
    return h


def _objective(m: pe.ConcreteModel, problem: Problem, h: list, smoothing: float):
    """J = a T + b E (docs/model.md section 4), plus the smoothing term rho E(tau)
    (section 5), as an expression.
    """
    N, nu, legs = m.N, m.nu, len(m.nodes)
    lo, hi = problem.tau_min, problem.tau_max
    a = float(problem.time_weight)
    b = float(problem.energy_weight)
    total = sum(m.T[l] for l in range(legs)) if legs > 1 else m.T[0]
    objective = a * total if a != 1.0 else total
    if b > 0:  # + b E, E = sum_k h_k sum_j k_j phi(u_kj) (docs/model.md section 4)
        from auvplan.model.problem import POWER_EPS

        k_j, e = problem.power, POWER_EPS * (np.asarray(hi) - np.asarray(lo))
        objective = objective + b * sum(
            h[k] * float(k_j[j]) * ((m.tau[k, j] ** 2 + float(e[j]) ** 2) ** 0.75
                                    - float(e[j]) ** 1.5)
            for k in range(N) for j in range(nu) if k_j[j] > 0)
    if smoothing > 0:  # J = T + rho E(tau) (docs/model.md section 5)
        c, r = Effort.of(problem)
        objective = objective + float(smoothing) / N * sum(
            ((m.tau[k, j] - float(c[j])) / float(r[j])) ** 2
            for k in range(N) for j in range(nu))
    return objective


def _rate_limits(m: pe.ConcreteModel, problem: Problem, h: list) -> None:
    """Thrust-rate limits |tau_k - tau_k-1| <= r_j h_k, tau_-1 the initial thrust
    (docs/methods.md, "Thruster rate limits"); linear in tau and T.
    """
    rate = np.asarray(problem.rate_limit, float)
    u0 = np.asarray(problem.initial_thrust, float)
    rated = [j for j in range(m.nu) if np.isfinite(rate[j])]
    if rated:
        m.rate_up = pe.Constraint(m.Kint, rated)
        m.rate_down = pe.Constraint(m.Kint, rated)
        for k in range(m.N):
            for j in rated:
                step = m.tau[k, j] - (m.tau[k - 1, j] if k > 0 else float(u0[j]))
                m.rate_up[k, j] = step - float(rate[j]) * h[k] <= 0
                m.rate_down[k, j] = -step - float(rate[j]) * h[k] <= 0


def _clearance(m: pe.ConcreteModel, problem: Problem) -> None:
    """The seabed's and the keep-out zones' rows ``clearance[k, c]``, g(p_k) <= 0 at every
    interior node (docs/model.md section 2e; :mod:`auvplan.model.obstacles`).
    """
    from auvplan.model.obstacles import PathConstraints
    from auvplan.model.ops import math_for

    rows = PathConstraints.of(problem)
    if rows is None:
        return
    ops = math_for(m.chi[0, 0])   # Pyomo's functions
    m.ClearRows = pe.RangeSet(0, rows.count - 1)
    m.clearance = pe.Constraint(pe.RangeSet(1, m.N - 1), m.ClearRows)
    for k in range(1, m.N):
        g = rows.expressions([m.chi[k, 0], m.chi[k, 1], m.chi[k, 2]], ops)
        for c, expr in enumerate(g):
            m.clearance[k, c] = expr <= 0


def initialise(m: pe.ConcreteModel, T: float, chi: np.ndarray, tau: np.ndarray,
               costate: np.ndarray | None = None, bound_dual: np.ndarray | None = None):
    """Set the values (and optionally the multipliers) of a model.

    Parameters
    ----------
    T : float or ndarray, shape (legs,)
        The final time, or the legs' durations.
    chi : ndarray, shape (N + 1, 12)
    tau : ndarray, shape (N, 6)
    costate : ndarray, shape (N, 12), optional
        Defect multipliers.
    bound_dual : ndarray, shape (N, 6), optional
        Multipliers of the thrust bounds (z_U - z_L).
    """
    N, nx, nu = m.N, m.nx, m.nu
    for l, T_l in enumerate(leg_durations(T, m.nodes)):
        m.T[l].set_value(float(T_l), skip_validation=True)
    for k in range(N + 1):
        for i in range(nx):
            m.chi[k, i].set_value(float(chi[k, i]), skip_validation=True)
    for k in range(N):
        for j in range(nu):
            m.tau[k, j].set_value(float(tau[k, j]), skip_validation=True)
    if costate is not None:
        for k in range(N):
            for i in range(nx):
                m.dual[m.defect[k, i]] = float(costate[k, i])
    if bound_dual is not None:
        for k in range(N):
            for j in range(nu):
                m.bound_dual[m.tau[k, j]] = float(bound_dual[k, j])


def leg_durations(T, nodes) -> np.ndarray:
    """The legs' durations (legs,) from T: an array of them as it is, or a final time
    split in proportion to the legs' interval counts.
    """
    T = np.atleast_1d(np.asarray(T, float))
    if T.size == len(nodes):
        return T
    return float(T.sum()) * np.asarray(nodes, float) / float(np.sum(nodes))


class Iterate(NamedTuple):
    """A point of the Heun NLP with its multipliers (what a level hands the next).

    Attributes
    ----------
    final_time : float
        T, s (the sum of the legs' durations).
    state : ndarray, shape (N + 1, n_x)
    control : ndarray, shape (N, n_u)
    costate : ndarray, shape (N, n_x)
        Defect multipliers (NaN where the backend gave none).
    bound_dual : ndarray, shape (N, n_u)
        Thrust-bound multipliers z_U - z_L.
    durations : ndarray, shape (legs,)
        T_l, s.
    nodes : tuple of int
        N_l, the legs' interval counts.
    """

    final_time: float
    state: np.ndarray
    control: np.ndarray
    costate: np.ndarray
    bound_dual: np.ndarray
    durations: np.ndarray
    nodes: tuple

    @property
    def time(self) -> np.ndarray:
        """The grid times (N + 1,), s (:func:`grid_times`)."""
        return grid_times(self.durations, self.nodes)


def extract(m: pe.ConcreteModel) -> Iterate:
    """Read a model's values and multipliers back as an :class:`Iterate`."""
    N, nx, nu = m.N, m.nx, m.nu
    chi = np.array([[m.chi[k, i].value for i in range(nx)] for k in range(N + 1)], float)
    tau = np.array([[m.tau[k, j].value for j in range(nu)] for k in range(N)], float)
    lam = np.array([[m.dual.get(m.defect[k, i], np.nan) for i in range(nx)]
                    for k in range(N)], float)
    z = np.array([[m.bound_dual.get(m.tau[k, j], 0.0) for j in range(nu)] for k in range(N)],
                 float)
    T = np.array([m.T[l].value for l in range(len(m.nodes))], float)
    return Iterate(float(T.sum()), chi, tau, lam, z, T, tuple(m.nodes))


def heun_defects(problem: Problem, T, chi: np.ndarray, tau: np.ndarray,
                 nodes=None) -> np.ndarray:
    """The Heun defects evaluated with numpy, independently of Pyomo.

    Parameters
    ----------
    T : float or ndarray, shape (legs,)
        The final time (one leg), or the legs' durations with ``nodes``.
    nodes : sequence of int, optional
        The legs' interval counts (default: one leg).

    Returns
    -------
    ndarray, shape (N, n_x)
        chi_{k+1} - chi_k - h_k/2 (k1 + k2), vectorised over the grid.
    """
    N = tau.shape[0]
    nodes = (N,) if nodes is None else tuple(nodes)
    h = np.diff(grid_times(leg_durations(T, nodes), nodes))
    F = problem.model.rhs_array
    k1 = F(chi[:-1].T, tau.T)
    k2 = F(chi[:-1].T + h * k1, tau.T)
    return (chi[1:].T - chi[:-1].T - h / 2 * (k1 + k2)).T


def interpolate(it: Iterate, N_new):
    """Carry a solution on N intervals over to N_new intervals (warm start), leg by leg.

    In each leg, states are interpolated linearly in normalised time; controls, defect
    multipliers (costate estimates, independent of N) and thrust-bound multipliers are
    sampled at the new interval midpoints; bound multipliers scale with N_l / N_new_l,
    since each bound constraint then carries a smaller share of the objective's
    sensitivity.

    Parameters
    ----------
    N_new : int or sequence of int
        The new interval count (per leg).

    Returns
    -------
    tuple
        (chi (N_new + 1, n_x), tau (N_new, n_u), costate (N_new, n_x),
        bound_dual (N_new, n_u)).
    """
    nodes = tuple(it.nodes)
    new = (int(N_new),) if np.ndim(N_new) == 0 else tuple(int(n) for n in N_new)
    ends = junction_nodes(nodes)
    chi_parts, tau_parts, lam_parts, z_parts = [it.state[:1]], [], [], []
    for l, (N, M) in enumerate(zip(nodes, new)):
        a, b = ends[l], ends[l + 1]
        s_old, s_new = np.linspace(0.0, 1.0, N + 1), np.linspace(0.0, 1.0, M + 1)
        chi = it.state[a:b + 1]
        chi_parts.append(np.column_stack([np.interp(s_new, s_old, chi[:, i])
                                          for i in range(chi.shape[1])])[1:])
        idx = a + np.minimum((((np.arange(M) + 0.5) / M) * N).astype(int), N - 1)
        tau_parts.append(it.control[idx])
        if it.costate is not None:
            lam_parts.append(it.costate[idx])
        if it.bound_dual is not None:
            z_parts.append(it.bound_dual[idx] * (N / M))
    return (np.vstack(chi_parts), np.vstack(tau_parts),
            np.vstack(lam_parts) if lam_parts else None,
            np.vstack(z_parts) if z_parts else None)
