r"""Heun's transcription of the time-optimal problem as a Pyomo model (docs/model.md section 5).

Grid t_k = k h, h = T/N, k = 0..N; unknowns chi_k (k = 0..N), tau_k held constant on
interval k (k = 0..N-1) and T. The defects of the explicit trapezoid rule

.. math::

    k_1 = F(\chi_k, \tau_k), \quad k_2 = F(\chi_k + h k_1, \tau_k), \quad
    \chi_{k+1} - \chi_k - \tfrac{h}{2}(k_1 + k_2) = 0,

with F = f + G tau from :mod:`auvplan.model`. The objective is T, plus, when
``smoothing`` (rho, s) is positive, the control-variation term of docs/model.md
section 5,

.. math::

    J = T + \rho \sum_{k=0}^{N-2} \sum_j \big((\tau_{k+1,j} - \tau_{k,j}) / r_j\big)^2,
    \quad r_j = \tau_{\max,j} - \tau_{\min,j},

which selects the smooth control among the near-equivalent chattering ones on singular
arcs (:func:`control_variation`). ``k1`` and the predictor state are named
``Expression`` components, so the NL writer emits each once as a defined variable
instead of copying it into every constraint that uses it.

The boundary states are variables with equal lower and upper bounds rather than fixed
variables: Pyomo 6.10's NL writer mis-writes the coefficient of a named expression that
fixing turns linear (measured: one defect of the first interval off by 3e-3), while
Ipopt's ``fixed_variable_treatment`` removes lb = ub variables exactly.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pyomo.environ as pe

from ..problem import Problem

#: Lower bound on the final time, s (keeps h = T/N away from zero).
T_MIN = 1e-3


def variation_scales(problem) -> np.ndarray:
    """r_j = tau_max_j - tau_min_j, shape (n_u,): the thrust range the variation of
    component j is measured in (a full-range jump of any component costs rho)."""
    r = np.asarray(problem.tau_max, float) - np.asarray(problem.tau_min, float)
    return np.where(r > 0, r, 1.0)


def variation_terms(tau, scales):
    """phi(d) = d^2 and its first two derivatives at d = (tau_{k+1,j} - tau_{k,j}) / r_j.

    Parameters
    ----------
    tau : ndarray, shape (N, n_u)
    scales : ndarray, shape (n_u,)
        :func:`variation_scales`.

    Returns
    -------
    tuple of ndarray, each (N - 1, n_u)
        phi, dphi/dd, d2phi/dd2.
    """
    d = np.diff(np.asarray(tau, float), axis=0) / scales
    return d * d, 2 * d, np.full_like(d, 2.0)


def control_variation(tau, scales) -> float:
    """V = sum_k sum_j ((tau_{k+1,j} - tau_{k,j}) / r_j)^2 of a control (N, n_u), its
    squared variation in thrust ranges; the smoothing term costs rho V (docs/model.md
    section 5)."""
    return float(np.sum(variation_terms(tau, scales)[0]))


def build_model(problem: Problem, N: int, smoothing: float = 0.0) -> pe.ConcreteModel:
    """Build the Heun NLP on N intervals.

    Parameters
    ----------
    problem : Problem
    N : int
        Number of grid intervals (N + 1 grid points).
    smoothing : float
        rho, s: weight of the control-variation term of the objective (0: J = T).

    Returns
    -------
    pyomo.environ.ConcreteModel
        Components ``T``, ``chi[k, i]``, ``tau[k, j]``, ``k1[k, i]``, ``pred[k, i]``,
        ``defect[k, i]`` and the objective ``final_time``; ``m.N`` holds N,
        ``m.smoothing`` rho. Values
        are unset; see :func:`initialise`.
    """
    if N < 2:
        raise ValueError("N must be at least 2")
    m = pe.ConcreteModel(name=f"heun_N{N}")
    m.N = N
    m.problem = problem
    m.K = pe.RangeSet(0, N)
    m.Kint = pe.RangeSet(0, N - 1)
    nx, nu = len(problem.chi0), len(problem.tau_min)
    m.nx, m.nu = nx, nu
    m.I = pe.RangeSet(0, nx - 1)
    m.J = pe.RangeSet(0, nu - 1)
    lo, hi = problem.tau_min, problem.tau_max
    T_lo, T_hi = getattr(problem, "final_time_bounds", (-np.inf, np.inf))
    T_lb = max(T_MIN, float(T_lo)) if np.isfinite(T_lo) else T_MIN
    T_ub = float(T_hi) if np.isfinite(T_hi) else None
    m.T = pe.Var(bounds=(T_lb, T_ub), initialize=min(max(1.0, T_lb), T_ub or np.inf))
    m.chi = pe.Var(m.K, m.I, initialize=0.0)
    m.tau = pe.Var(m.Kint, m.J, bounds=lambda m, k, j: (float(lo[j]), float(hi[j])),
                   initialize=0.0)
    # state limits on every interior node (docs/model.md section 4)
    lo_x = getattr(problem, "chi_min", None)
    hi_x = getattr(problem, "chi_max", None)
    for i in range(nx):
        lo_i = None if lo_x is None or not np.isfinite(lo_x[i]) else float(lo_x[i])
        hi_i = None if hi_x is None or not np.isfinite(hi_x[i]) else float(hi_x[i])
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

    # h = T / N with 1/N a mutable parameter: the step is then the same expression on
    # every grid (the casadi-map backend compiles it once for all N)
    m.inv_N = pe.Param(initialize=1.0 / N, mutable=True)
    h = m.T * m.inv_N
    # k1 and the predictor chi_k + h k1 are named expressions: defined variables of the
    # NL file, and one node each in the expression tree the mapped backend reads
    m.k1 = pe.Expression(m.Kint, m.I)
    m.pred = pe.Expression(m.Kint, m.I)
    m.defect = pe.Constraint(m.Kint, m.I)
    for k in range(N):
        tau_k = [m.tau[k, j] for j in range(nu)]
        k1 = problem.rhs([m.chi[k, i] for i in range(nx)], tau_k)
        for i in range(nx):
            m.k1[k, i] = k1[i]
            m.pred[k, i] = m.chi[k, i] + h * m.k1[k, i]          # chi_k + h k1
        k2 = problem.rhs([m.pred[k, i] for i in range(nx)], tau_k)
        for i in range(nx):
            m.defect[k, i] = (m.chi[k + 1, i] - m.chi[k, i]
                              - (h / 2) * (m.k1[k, i] + k2[i]) == 0)
    m.smoothing = float(smoothing)
    a = float(getattr(problem, "time_weight", 1.0))
    b = float(getattr(problem, "energy_weight", 0.0))
    objective = a * m.T if a != 1.0 else m.T
    if b > 0:  # + b E, E = h sum_k sum_j k_j phi(u_kj) (docs/model.md section 4)
        from ..problem import POWER_EPS

        k_j, e = problem.power, POWER_EPS * (np.asarray(hi) - np.asarray(lo))
        objective = objective + b * h * sum(
            float(k_j[j]) * ((m.tau[k, j] ** 2 + float(e[j]) ** 2) ** 0.75
                             - float(e[j]) ** 1.5)
            for k in range(N) for j in range(nu) if k_j[j] > 0)
    if smoothing > 0:  # J = T + rho V(tau) (docs/model.md section 5)
        r = variation_scales(problem)
        objective = objective + float(smoothing) * sum(
            ((m.tau[k + 1, j] - m.tau[k, j]) / float(r[j])) ** 2
            for k in range(N - 1) for j in range(nu))
    # thrust-rate limits |tau_k - tau_k-1| <= r_j h, tau_-1 the initial thrust
    # (docs/methods.md, "Thruster rate limits"); linear in tau and T
    rate = np.asarray(getattr(problem, "rate_limit", np.full(nu, np.inf)), float)
    u0 = np.asarray(getattr(problem, "initial_thrust", np.zeros(nu)), float)
    rated = [j for j in range(nu) if np.isfinite(rate[j])]
    if rated:
        m.rate_up = pe.Constraint(m.Kint, rated)
        m.rate_down = pe.Constraint(m.Kint, rated)
        for k in range(N):
            for j in rated:
                step = m.tau[k, j] - (m.tau[k - 1, j] if k > 0 else float(u0[j]))
                m.rate_up[k, j] = step - float(rate[j]) * h <= 0
                m.rate_down[k, j] = -step - float(rate[j]) * h <= 0
    m.final_time = pe.Objective(expr=objective, sense=pe.minimize)
    m.dual = pe.Suffix(direction=pe.Suffix.IMPORT_EXPORT)
    m.bound_dual = pe.Suffix(direction=pe.Suffix.LOCAL)  # ipopt z_U - z_L per variable
    return m


def initialise(m: pe.ConcreteModel, T: float, chi: np.ndarray, tau: np.ndarray,
               costate: np.ndarray | None = None, bound_dual: np.ndarray | None = None):
    """Set the values (and optionally the multipliers) of a model.

    Parameters
    ----------
    T : float
    chi : ndarray, shape (N + 1, 12)
    tau : ndarray, shape (N, 6)
    costate : ndarray, shape (N, 12), optional
        Defect multipliers.
    bound_dual : ndarray, shape (N, 6), optional
        Multipliers of the thrust bounds (z_U - z_L).
    """
    N, nx, nu = m.N, m.nx, m.nu
    m.T.set_value(float(T), skip_validation=True)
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


class Iterate(NamedTuple):
    """A point of the Heun NLP with its multipliers (what a level hands the next).

    Attributes
    ----------
    final_time : float
        T, s.
    state : ndarray, shape (N + 1, n_x)
    control : ndarray, shape (N, n_u)
    costate : ndarray, shape (N, n_x)
        Defect multipliers (NaN where the backend gave none).
    bound_dual : ndarray, shape (N, n_u)
        Thrust-bound multipliers z_U - z_L.
    """

    final_time: float
    state: np.ndarray
    control: np.ndarray
    costate: np.ndarray
    bound_dual: np.ndarray


def extract(m: pe.ConcreteModel) -> Iterate:
    """Read a model's values and multipliers back as an :class:`Iterate`."""
    N, nx, nu = m.N, m.nx, m.nu
    chi = np.array([[m.chi[k, i].value for i in range(nx)] for k in range(N + 1)], float)
    tau = np.array([[m.tau[k, j].value for j in range(nu)] for k in range(N)], float)
    lam = np.array([[m.dual.get(m.defect[k, i], np.nan) for i in range(nx)]
                    for k in range(N)], float)
    z = np.array([[m.bound_dual.get(m.tau[k, j], 0.0) for j in range(nu)] for k in range(N)],
                 float)
    return Iterate(float(m.T.value), chi, tau, lam, z)


def heun_defects(problem: Problem, T: float, chi: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The Heun defects evaluated with numpy, independently of Pyomo.

    Returns
    -------
    ndarray, shape (N, 12)
        chi_{k+1} - chi_k - h/2 (k1 + k2), vectorised over the grid.
    """
    N = tau.shape[0]
    h = T / N
    F = problem.model.rhs_array
    k1 = F(chi[:-1].T, tau.T)
    k2 = F(chi[:-1].T + h * k1, tau.T)
    return (chi[1:].T - chi[:-1].T - h / 2 * (k1 + k2)).T


def interpolate(it: Iterate, N_new: int):
    """Carry a solution on N intervals over to N_new intervals (warm start).

    States are interpolated linearly in normalised time; controls, defect multipliers
    (costate estimates, independent of N) and thrust-bound multipliers are sampled at
    the new interval midpoints; bound multipliers scale with N / N_new, since each
    bound constraint then carries a smaller share of the objective's sensitivity.

    Returns
    -------
    tuple
        (chi (N_new + 1, 12), tau (N_new, 6), costate (N_new, 12),
        bound_dual (N_new, 6)).
    """
    chi, tau, costate, bound_dual = it.state, it.control, it.costate, it.bound_dual
    N = tau.shape[0]
    s_old = np.linspace(0.0, 1.0, N + 1)
    s_new = np.linspace(0.0, 1.0, N_new + 1)
    chi_new = np.column_stack([np.interp(s_new, s_old, chi[:, i])
                               for i in range(chi.shape[1])])
    mid = (np.arange(N_new) + 0.5) / N_new
    idx = np.minimum((mid * N).astype(int), N - 1)
    lam_new = None if costate is None else costate[idx]
    z_new = None if bound_dual is None else bound_dual[idx] * (N / N_new)
    return chi_new, tau[idx], lam_new, z_new
