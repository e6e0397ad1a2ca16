"""The time-optimal control problem of a mission, independent of any method.

    min T  subject to  chi' = f(chi) + G tau,  chi(0) = chi_0,  chi(T) = chi_T,
                       tau_min <= tau(t) <= tau_max,  chi_min <= chi(t) <= chi_max

(docs/model.md sections 4-5). Both methods take a :class:`Problem`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import Mission
from .model import VehicleModel


@dataclass(frozen=True)
class Problem:
    """A minimum-time transfer.

    Attributes
    ----------
    model : VehicleModel
        The dynamics chi' = f(chi) + G tau.
    chi0, chiT : ndarray, shape (12,)
        Initial and target state.
    tau_min, tau_max : ndarray, shape (6,)
        Thrust bounds, N and N m.
    chi_min, chi_max : ndarray, shape (12,)
        State limits along the transfer (the mission's ``state_bounds``; -inf / inf
        where open, the default).
    """

    model: VehicleModel
    chi0: np.ndarray
    chiT: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray
    chi_min: np.ndarray = field(default_factory=lambda: np.full(12, -np.inf))
    chi_max: np.ndarray = field(default_factory=lambda: np.full(12, np.inf))

    @property
    def control_names(self) -> tuple:
        """X ... N, or the vehicle's thruster names."""
        vehicle = getattr(self.model, "vehicle", None)
        if vehicle is not None:
            return vehicle.control_names
        return tuple(f"u{j}" for j in range(len(self.tau_min)))

    @property
    def body_thrust_range(self) -> tuple:
        """(lowest, highest) body force and moment per axis X ... N that the controls
        can give on their own, shape (6,) each: tau = B u over the box of u."""
        B = np.asarray(getattr(self.model, "B", np.eye(len(self.tau_min))), float)
        a, b = B * np.asarray(self.tau_min, float), B * np.asarray(self.tau_max, float)
        return np.minimum(a, b).sum(axis=1), np.maximum(a, b).sum(axis=1)

    @property
    def state_limited(self) -> np.ndarray:
        """Indices of the state components with a finite limit."""
        return np.flatnonzero(np.isfinite(self.chi_min) | np.isfinite(self.chi_max))

    def state_violation(self, chi) -> np.ndarray:
        """How far states (K, 12) lie outside the limits, per component: (K, 12) >= 0."""
        chi = np.asarray(chi, float)
        return np.maximum(np.maximum(self.chi_min - chi, chi - self.chi_max), 0.0)

    @classmethod
    def from_mission(cls, mission: Mission) -> "Problem":
        v = mission.vehicle
        bounds = np.asarray(mission.state_bounds, float)
        return cls(VehicleModel(v), np.asarray(mission.initial_state, float),
                   np.asarray(mission.final_state, float),
                   np.asarray(v.thrust_min, float), np.asarray(v.thrust_max, float),
                   chi_min=bounds[:, 0].copy(), chi_max=bounds[:, 1].copy())

    def rhs(self, chi, tau):
        """chi' = f(chi) + G tau, on any argument type the model accepts."""
        return self.model.rhs(chi, tau)


def body_thrust_range(problem) -> tuple:
    """:attr:`Problem.body_thrust_range` of any problem-like object (its control bounds
    taken as body forces when it has no allocation)."""
    rng = getattr(problem, "body_thrust_range", None)
    if rng is not None:
        return rng
    return np.asarray(problem.tau_min, float), np.asarray(problem.tau_max, float)
