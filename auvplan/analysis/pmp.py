r"""Pontryagin check of an NLP solution (docs/model.md section 7).

With Ipopt's Lagrangian :math:`L = T + \sum_k \lambda_k^T c_k` of the Heun defects
:math:`c_k = \chi_{k+1} - \chi_k - \tfrac h2 (k_1 + k_2)`, stationarity in
:math:`\chi_k` is the discrete adjoint equation
:math:`\lambda_{k-1} - \lambda_k = h\,\partial_\chi(\lambda^T F) + O(h^2)`, so the
defect multipliers estimate the costate :math:`\lambda(t_k)` with no factor of the
grid size (they converge as N grows). Stationarity in :math:`\tau_k` reads
:math:`-h\,\lambda_k^T g_i + z^U_{k,i} - z^L_{k,i} = 0`, so the switching function
:math:`\varphi_i = \lambda^T g_i` (:math:`g_i` the i-th column of G) prescribes
:math:`\tau_i = \beta_i` where :math:`\varphi_i > 0` and :math:`\tau_i = \alpha_i`
where :math:`\varphi_i < 0`, the maximum principle's rule; where :math:`\varphi_i`
stays near zero the arc is singular. Stationarity in T normalises the Hamiltonian:
:math:`H = \lambda^T (f + G\tau) \equiv 1` along the solution.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from auvplan.methods.result import NlpResult, StppResult
from auvplan.model.problem import Problem

#: |phi_i| below this fraction of max |phi_i| does not prescribe a bound.
DECISIVE = 1e-2
#: |phi_i| below this fraction of max |phi_i| for at least SINGULAR_MIN_FRACTION of T is
#: flagged as a singular arc, whatever the control does there (on a coarse grid the
#: discretised singular control chatters between the bounds).
SINGULAR = 1e-3
SINGULAR_MIN_FRACTION = 0.02


@dataclass
class PmpReport:
    """The maximum-principle diagnostics of an NLP solution.

    Attributes
    ----------
    time : ndarray, shape (N,)
        Start of each interval, s.
    costate : ndarray, shape (N, 12)
    switching : ndarray, shape (N, nu)
        phi_i = lambda^T g_i.
    hamiltonian : ndarray, shape (N,)
    consistency : dict
        Per thrust component: the fraction of intervals with a decisive phi_i whose
        control sits at the bound that the sign of phi_i prescribes.
    decisive : dict
        Per component: the fraction of intervals where |phi_i| is decisive.
    singular_arcs : dict
        Per component: [(start, end), ...] of flagged singular arcs, s.
    """

    time: np.ndarray
    costate: np.ndarray
    switching: np.ndarray
    hamiltonian: np.ndarray
    consistency: dict
    decisive: dict
    singular_arcs: dict = field(default_factory=dict)

    @property
    def hamiltonian_mean(self) -> float:
        """The mean of H over the plan (1 on a time-optimal extremal)."""
        return float(np.mean(self.hamiltonian))

    @property
    def hamiltonian_spread(self) -> float:
        """Standard deviation of H relative to its mean."""
        return float(np.std(self.hamiltonian) / abs(np.mean(self.hamiltonian)))

    def summary(self) -> dict:
        """The report's numbers, as ``auvplan check --json`` prints them."""
        return {"hamiltonian_mean": self.hamiltonian_mean,
                "hamiltonian_spread": self.hamiltonian_spread,
                "consistency": self.consistency, "decisive": self.decisive,
                "singular_arcs": self.singular_arcs}


def check_nlp(result, problem=None, names=None, bound_tol=1e-3) -> PmpReport:
    """The Pontryagin diagnostics of an NLP result.

    Parameters
    ----------
    result : NlpResult
    problem : Problem, optional
        Defaults to the result's stored mission. Anything with ``model.G``,
        ``model.rhs_array``, ``tau_min`` and ``tau_max`` works.
    bound_tol : float
        A control within this fraction of its range from a bound is at the bound.
    """
    if problem is None:
        problem = Problem.from_mission(result.mission)
    names = _names(problem, names)
    pieces = _Pieces(result.time[:-1], np.diff(result.time), result.time[:-1],
                     result.costate, result.state[:-1], result.control)
    return _diagnose(problem, pieces, names, bound_tol)


class _Pieces(NamedTuple):
    """K pieces of a plan: piece k covers [start[k], start[k] + duration[k]) s, and
    costate, state (K, 12) and control (K, 6) are given at its time ``at[k]`` s.
    """

    start: np.ndarray
    duration: np.ndarray
    at: np.ndarray
    costate: np.ndarray
    state: np.ndarray
    control: np.ndarray


def _diagnose(problem, pieces: _Pieces, names, bound_tol) -> PmpReport:
    """Switching functions, Hamiltonian, sign consistency and singular arcs of K
    pieces.
    """
    start, duration, at, costate, state, control = pieces
    lam = np.asarray(costate, float)
    G = np.asarray(problem.model.G, float)
    phi = lam @ G                                                   # phi_i = lambda . g_i
    F = problem.model.rhs_array(np.asarray(state, float).T, np.asarray(control, float).T).T
    H = np.einsum("ki,ki->k", lam, F)
    lo, hi = np.asarray(problem.tau_min), np.asarray(problem.tau_max)
    span = hi - lo
    u = np.asarray(control, float)
    at_hi, at_lo = u >= hi - bound_tol * span, u <= lo + bound_tol * span
    T = float(np.sum(duration))
    consistency, decisive, singular = {}, {}, {}
    for j, name in enumerate(names[: phi.shape[1]]):
        scale = np.abs(phi[:, j]).max() or 1.0
        dec = np.abs(phi[:, j]) > DECISIVE * scale
        ok = ((phi[:, j] > 0) & at_hi[:, j]) | ((phi[:, j] < 0) & at_lo[:, j])
        consistency[name] = float(ok[dec].mean()) if dec.any() else float("nan")
        decisive[name] = float(dec.mean())
        near = np.abs(phi[:, j]) < SINGULAR * scale
        arcs, first = [], None
        for k in range(len(near) + 1):
            if k < len(near) and near[k]:
                first = k if first is None else first
            elif first is not None:
                if duration[first:k].sum() >= SINGULAR_MIN_FRACTION * T:
                    arcs.append((float(start[first]),
                                 float(start[k - 1] + duration[k - 1])))
                first = None
        singular[name] = arcs
    return PmpReport(time=np.asarray(at, float), costate=lam, switching=phi,
                     hamiltonian=H, consistency=consistency, decisive=decisive,
                     singular_arcs=singular)


def _names(problem, names):
    """The controls' names: given, the problem's (thrusters), or X ... N."""
    if names is not None:
        return tuple(names)
    return tuple(problem.control_names)


def check_stpp(result, problem=None, sub: int = 40, names=None,
               bound_tol=1e-3) -> PmpReport:
    """The same diagnostics for an STPP plan, from its terminal multipliers.

    With ``L = t_f + y^T x(t_f)``, the costate at t_f is ``-y`` and
    ``lambda(t) = (dx(t_f)/dx(t))^T lambda(t_f)``: each arc is cut into ``sub`` pieces
    with the same thrust and lambda is carried back through their transition matrices
    (the shooting's variational equations). Stationarity in each duration gives
    ``H = 1`` at the end of every arc; inside the arcs, and for the sign rule, an STPP
    plan is not an extremal of the original problem, which the consistency measures.
    """
    from auvplan.methods.stpp.method import auv_system
    from auvplan.methods.stpp.shooting import Shooting, Tolerances

    if result.ramp > 0 or result.ramps is not None:
        raise ValueError("the Pontryagin check of a plan with ramps is not implemented")
    if result.terminal_multipliers is None:
        raise ValueError("the result holds no terminal multipliers")
    if problem is None:
        problem = Problem.from_mission(result.mission)
    d = np.repeat(np.asarray(result.durations, float) / sub, sub)
    u = np.repeat(np.asarray(result.thrusts, float), sub, axis=0)
    sh = Shooting(auv_system(problem), problem.chi0, len(d) - 1,
                  tol=Tolerances(result.options.get("rtol", 1e-11),
                                 result.options.get("atol", 1e-12)))
    sh._evaluate(sh.join(d, u))
    lam = -np.asarray(result.terminal_multipliers, float)
    lams = [lam]                                   # lambda at the end of each piece,
    for _, Phi in reversed(sh.trace[1:]):          # carried back over the later ones
        lam = Phi.T @ lam                          # (the first piece's Phi: not needed)
        lams.append(lam)
    lams = np.array(lams[::-1])
    xs = np.array([x for x, _ in sh.trace])                     # states at piece ends
    t_end = np.cumsum(d)
    return _diagnose(problem, _Pieces(t_end - d, d, t_end, lams, xs, u),
                     _names(problem, names), bound_tol)


@functools.singledispatch
def check(result, *args, **kwargs) -> PmpReport:
    """The Pontryagin diagnostics of a result: :func:`check_nlp` of an NLP result,
    :func:`check_stpp` of an STPP plan (the other arguments as there).
    """
    raise TypeError(f"no Pontryagin check for {type(result).__name__}")


check.register(NlpResult, check_nlp)
check.register(StppResult, check_stpp)
