"""The time-optimal control problem of a mission, independent of any method.

    min T  subject to  chi' = f(chi) + G tau,  chi(0) = chi_0,  chi(T) = chi_T,
                       tau_min <= tau(t) <= tau_max

(docs/model.md sections 4-5). Both methods take a :class:`Problem`.
"""
from __future__ import annotations

from dataclasses import dataclass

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
    """

    model: VehicleModel
    chi0: np.ndarray
    chiT: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray

    @classmethod
    def from_mission(cls, mission: Mission) -> "Problem":
        v = mission.vehicle
        return cls(VehicleModel(v), np.asarray(mission.initial_state, float),
                   np.asarray(mission.final_state, float),
                   np.asarray(v.thrust_min, float), np.asarray(v.thrust_max, float))

    def rhs(self, chi, tau):
        """chi' = f(chi) + G tau, on any argument type the model accepts."""
        return self.model.rhs(chi, tau)
