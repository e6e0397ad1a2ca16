"""The interface of a model the methods plan with: chi' = f(chi) + G tau.

:class:`~auvplan.model.vehicle.VehicleModel` (Fossen's 6-DOF vehicle) is the model of
every mission; a hand-written model (the double integrator of the tests, whose optimum
is known in closed form) is the other kind. Both evaluate ``rhs`` on floats, numpy,
Pyomo and CasADi arguments alike; the defaults here are those of a model whose numbers
are constants of its code (no runtime parameters theta, no batch of vehicles).
"""
from __future__ import annotations

from typing import Any

import numpy as np


class Dynamics:
    """chi' = f(chi, tau): what the methods, the re-flights and the checks read.

    Subclasses implement :meth:`rhs` (on any argument type) and :meth:`rhs_array` (on
    numpy arrays, a column per state), and give ``G`` (n_x, n_u), the control's
    constant input matrix, where the checks of Pontryagin's conditions need it.
    """

    #: Vehicles of a batched model (None: one).
    size: int | None = None
    G: Any = None
    #: States after the 12 of (eta, nu): the lagged thrusts, then the plan's clock t
    #: (its index; None without one), docs/model.md sections 2b and 2d.
    n_lag: int = 0
    clock: int | None = None

    def rhs(self, chi, tau, ops=None):
        """chi' on any argument type (a sequence of the n_x components)."""
        raise NotImplementedError

    def rhs_array(self, chi, tau) -> np.ndarray:
        """chi' on numpy arrays: (n_x,) or (n_x, K) for K states at once."""
        raise NotImplementedError

    def casadi_rhs(self, parametric: bool = True):
        """chi' as a CasADi ``Function`` (STPP's arcs need one): ``F(chi, tau, theta)``,
        or ``F(chi, tau)`` with the numbers as constants.
        """
        raise NotImplementedError(f"{type(self).__name__} has no CasADi right-hand side")

    @property
    def parameters(self) -> np.ndarray:
        """theta, the model's numbers given to compiled kernels at run time (none)."""
        return np.zeros(0)

    @property
    def structure(self) -> tuple:
        """What compiled kernels depend on besides theta: this model itself."""
        return ("model", id(self))

    def parametric(self, theta) -> Dynamics:
        """The same physics with theta symbolic (nothing to replace: itself)."""
        return self
