"""Independent re-integration of a stored plan (Dymos' habit: re-simulate every optimum).

The stored control is flown with DOP853 from the stored initial state
(:mod:`auvplan.numerics.flight`), and the state reached at the final time is compared with the
target, the states at the legs' ends with the waypoints. For an STPP plan this checks the
shooting (errors ~1e-9 or better); for an NLP
control it measures the error of Heun's scheme on that grid.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvplan.model.problem import Problem
from auvplan.numerics.flight import DEFAULT_TOLERANCE, STATE_TOLERANCE, dense_violation, fly_legs

__all__ = ["DEFAULT_TOLERANCE", "STATE_TOLERANCE", "Verification", "verify"]


@dataclass
class Verification:
    """Outcome of a re-integration.

    Attributes
    ----------
    terminal_error : float
        max |chi(T) - chi_T| over the 12 components.
    position_error : float
        |(x, y, z)(T) - target|, m.
    attitude_error : float
        max |(phi, theta, psi)(T) - target|, rad.
    final_state : ndarray, shape (12,)
    state_violation : float
        The largest violation of the mission's state limits on the dense re-flight
        (0 without limits), in the component's units.
    state_violation_component : str
        The state component where it occurs ("" if none).
    waypoint_miss : ndarray, shape (legs - 1,)
        How far the re-flown states at the legs' inner ends miss the waypoints
        (:meth:`auvplan.config.loader.Waypoint.miss`).
    """

    terminal_error: float
    position_error: float
    attitude_error: float
    final_state: np.ndarray
    state_violation: float = 0.0
    state_violation_component: str = ""
    waypoint_miss: np.ndarray = None

    @property
    def error(self) -> float:
        """The largest of the terminal error and the waypoint misses: what
        ``auvplan verify`` holds against its tolerance.
        """
        inner = self.waypoint_miss if self.waypoint_miss is not None else ()
        return float(max([self.terminal_error, *inner]))


def verify(result, problem: Problem | None = None) -> Verification:
    """Re-integrate the stored control of ``result``: the terminal error, and with
    state limits their largest violation on a dense re-flight (:data:`CHECK_POINTS`).
    """
    if problem is None:
        problem = Problem.from_mission(result.mission)
    state = np.asarray(result.state, float)
    chi0 = state[0] if len(state) and state.shape[1] == len(problem.chi0) else problem.chi0
    segments = result.segments()
    violation, component = 0.0, ""
    if problem.path_limited:
        violation, component, xf = dense_violation(problem, segments, chi0)
        if not np.all(np.isfinite(xf)):
            violation, component = 0.0, ""  # the terminal error reports the failure
    ends = result.segment_leg_ends()
    if problem.path_limited:   # the dense flight gave the final state: the legs'
        inner = fly_legs(problem.model, segments, chi0, ends[:-1])   # inner ends only
    else:
        states = fly_legs(problem.model, segments, chi0, ends)
        inner, xf = states[:-1], states[-1]
    xf = xf[:len(problem.chiT)]   # a lagged thrust's final value is free
    err = np.abs(xf - problem.chiT)
    return Verification(terminal_error=float(np.max(err)),
                        position_error=float(np.linalg.norm(xf[:3] - problem.chiT[:3])),
                        attitude_error=float(np.max(err[3:6])), final_state=xf,
                        state_violation=violation, state_violation_component=component,
                        waypoint_miss=problem.waypoint_miss(inner))
