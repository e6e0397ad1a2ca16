"""The time-optimal control problem of a mission, independent of any method.

    min T  subject to  chi' = f(chi) + G tau,  chi(0) = chi_0,  chi(T) = chi_T,
                       tau_min <= tau(t) <= tau_max,  chi_min <= chi(t) <= chi_max

(docs/model.md sections 4-5). Both methods take a :class:`Problem`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from auvplan.config.errors import ConfigError
from auvplan.config.fields import mission_box
from auvplan.config.loader import Mission, Objective
from auvplan.model.dynamics import Dynamics
from auvplan.model.field import SplineField, fit
from auvplan.model.vehicle import VehicleModel


@dataclass(frozen=True)
class Problem:
    """A minimum-time transfer.

    Attributes
    ----------
    model : VehicleModel
        The dynamics chi' = f(chi) + G tau.
    chi0 : ndarray, shape (n_x,)
        Initial state (with a thruster lag: and the initial thrusts).
    chiT : ndarray, shape (12,)
        Target state (the thrusts at the end are free).
    tau_min, tau_max : ndarray, shape (6,)
        Thrust bounds, N and N m.
    chi_min, chi_max : ndarray, shape (12,)
        State limits along the transfer (the mission's ``state_bounds``; -inf / inf
        where open, the default).
    """

    model: Dynamics
    chi0: np.ndarray
    chiT: np.ndarray
    tau_min: np.ndarray
    tau_max: np.ndarray
    # the defaults None are filled in by __post_init__ (their sizes are the problem's)
    chi_min: np.ndarray = None  # type: ignore[assignment]  # (n_x,), -inf where open
    chi_max: np.ndarray = None  # type: ignore[assignment]  # (n_x,), inf where open
    time_weight: float = 1.0
    energy_weight: float = 0.0
    final_time_bounds: tuple = (-np.inf, np.inf)
    power: np.ndarray = None  # type: ignore[assignment]  # (n_u,), W
    rate_limit: np.ndarray = None  # type: ignore[assignment]  # (n_u,), inf: none
    initial_thrust: np.ndarray = None  # type: ignore[assignment]  # (n_u,): lag, rates
    waypoints: tuple = ()               # config.Waypoint, passed in order: one leg each
    #: The seabed's depth as a spline (m, positive down) and the altitude kept above
    #: it: z <= depth(x, y) - altitude along the path (docs/model.md section 2e).
    seabed: SplineField | None = None
    altitude: float = 0.0
    #: Keep-out zones (auvplan.config.loader.KeepOutZone) held at every node.
    keep_out: tuple = ()
    #: The mission the problem was built from (None for a problem built by hand).
    mission: Mission | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if self.chi_min is None:
            object.__setattr__(self, "chi_min", np.full(len(self.chi0), -np.inf))
        if self.chi_max is None:
            object.__setattr__(self, "chi_max", np.full(len(self.chi0), np.inf))
        if self.power is None:
            from auvplan.config.loader import DEFAULT_POWER_COEFFICIENT

            object.__setattr__(self, "power",
                               np.full(len(self.tau_min), DEFAULT_POWER_COEFFICIENT))
        if self.rate_limit is None:
            object.__setattr__(self, "rate_limit", np.full(len(self.tau_min), np.inf))
        if self.initial_thrust is None:
            object.__setattr__(self, "initial_thrust", np.zeros(len(self.tau_min)))

    @property
    def legs(self) -> int:
        """Number of legs, one more than the waypoints (docs/methods.md, "Waypoints")."""
        return len(self.waypoints) + 1

    @property
    def clock(self) -> int | None:
        """The index of the plan's clock t in the state (a current that varies in
        time), or None.
        """
        return self.model.clock

    def junctions(self) -> np.ndarray:
        """Guesses of the state at the legs' ends, shape (legs + 1, n_x): chi_0, the
        waypoints, chi_T. A component a waypoint leaves free is interpolated linearly
        (in the leg count) between the nearest ends that give it; the thrusts of a
        lagged vehicle are held at their initial values.
        """
        nx = len(self.chi0)
        rows = np.full((self.legs + 1, nx), np.nan)
        rows[0] = self.chi0
        rows[-1, :len(self.chiT)] = self.chiT
        rows[-1, len(self.chiT):] = self.chi0[len(self.chiT):]
        for k, w in enumerate(self.waypoints):
            rows[k + 1, :12] = w.state
            rows[k + 1, 12:] = self.chi0[12:]
        s = np.arange(self.legs + 1, dtype=float)
        for i in range(nx):
            known = np.isfinite(rows[:, i])
            rows[:, i] = np.interp(s, s[known], rows[known, i])
        return rows

    def leg(self, start, end) -> "Problem":
        """The one-leg problem from the state ``start`` to ``end`` (n_x or 12), e.g.
        between two rows of :meth:`junctions` (time estimates, the stop-and-go start).
        """
        return dataclasses.replace(self, chi0=np.asarray(start, float),
                                   chiT=np.asarray(end, float)[:len(self.chiT)],
                                   waypoints=())

    def waypoint_miss(self, states) -> np.ndarray:
        """How far the states at the legs' inner ends (legs - 1, n_x) miss the
        waypoints (:meth:`auvplan.config.loader.Waypoint.miss`), shape (legs - 1,).
        """
        return np.array([w.miss(x) for w, x in zip(self.waypoints, states)], float)

    def minimum_time(self) -> Problem:
        """The same transfer with the objective T and the final time free."""
        mission = (dataclasses.replace(self.mission, objective=Objective())
                   if self.mission is not None else None)
        return dataclasses.replace(self, time_weight=1.0, energy_weight=0.0,
                                   final_time_bounds=(-np.inf, np.inf), mission=mission)

    def require_mission(self) -> Mission:
        """The mission the problem was built from (a method's result records it)."""
        if self.mission is None:
            raise ValueError("this problem was not built from a mission "
                             "(Problem.from_mission)")
        return self.mission

    @property
    def is_time_optimal(self) -> bool:
        """The objective is T alone."""
        return self.energy_weight == 0.0

    def energy_rate(self, u) -> np.ndarray:
        """P(u) = sum_j k_j phi(u_j), W, for controls (..., n_u) (docs/model.md s. 4)."""
        return np.sum(self.power * power_terms(u, self.tau_max - self.tau_min)[0], axis=-1)

    def energy(self, durations, controls) -> float:
        """E = sum_i d_i P(u_i) of a piecewise-constant control, J."""
        return float(np.dot(np.asarray(durations, float), self.energy_rate(controls)))

    @property
    def control_names(self) -> tuple:
        """X ... N, or the vehicle's thruster names."""
        if isinstance(self.model, VehicleModel):
            return self.model.vehicle.control_names
        return tuple(f"u{j}" for j in range(len(self.tau_min)))

    @property
    def body_thrust_range(self) -> tuple:
        """(lowest, highest) body force and moment per axis X ... N that the controls
        can give on their own, shape (6,) each: tau = B u over the box of u.
        """
        B = (np.asarray(self.model.B, float) if isinstance(self.model, VehicleModel)
             else np.eye(len(self.tau_min)))   # a model without an allocation: u is tau
        a, b = B * np.asarray(self.tau_min, float), B * np.asarray(self.tau_max, float)
        return np.minimum(a, b).sum(axis=1), np.maximum(a, b).sum(axis=1)

    @property
    def path_limited(self) -> bool:
        """Limits hold along the path: state limits, a seabed or keep-out zones."""
        return bool(len(self.state_limited)) or self.seabed is not None or bool(self.keep_out)

    @property
    def state_limited(self) -> np.ndarray:
        """Indices of the state components with a finite limit."""
        return np.flatnonzero(np.isfinite(self.chi_min) | np.isfinite(self.chi_max))

    def state_violation(self, chi) -> np.ndarray:
        """How far states (K, n_x) lie outside the limits, per component: (K, n_x) >= 0."""
        chi = np.asarray(chi, float)
        return np.maximum(np.maximum(self.chi_min - chi, chi - self.chi_max), 0.0)

    @classmethod
    def from_mission(cls, mission: Mission) -> "Problem":
        """The problem of a mission. With a thruster lag the state is (chi, u): chi0
        holds the mission's ``initial_thrust`` after the 12 components, chiT the 12
        components only (the final thrust is free), and the thrusts are not limited
        beyond their bounds, which the lag keeps (docs/model.md section 2b).
        """
        v = mission.vehicle
        bounds = np.asarray(mission.state_bounds, float).copy()
        obj = mission.objective
        current, seabed = (_window(grid, mission, bounds) for grid in
                           (mission.current_field,
                            None if mission.seabed is None else mission.seabed.grid))
        model = VehicleModel(v, mission.current, current)
        chi0 = np.asarray(mission.initial_state, float)
        lo, hi = bounds[:, 0].copy(), bounds[:, 1].copy()
        if model.n_lag:
            chi0 = np.concatenate([chi0, np.asarray(mission.initial_thrust, float)])
            lo = np.concatenate([lo, np.full(model.n_lag, -np.inf)])
            hi = np.concatenate([hi, np.full(model.n_lag, np.inf)])
        if model.clock is not None:   # t from 0, within the current's time window
            assert current is not None
            k = current.axes.index("t")
            chi0 = np.concatenate([chi0, [0.0]])
            lo = np.concatenate([lo, [current.lower[k]]])
            hi = np.concatenate([hi, [current.upper[k]]])
        # the plan keeps thrust_reserve of every range for the feedback (docs/methods.md,
        # "Tracking"): the bounds move in by reserve * range / 2 at each end
        lo_u, hi_u = np.asarray(v.thrust_min, float), np.asarray(v.thrust_max, float)
        room = 0.5 * float(mission.thrust_reserve) * (hi_u - lo_u)
        return cls(model, chi0, np.asarray(mission.final_state, float), lo_u + room,
                   hi_u - room,
                   chi_min=lo, chi_max=hi,
                   time_weight=obj.time_weight, energy_weight=obj.energy_weight,
                   final_time_bounds=tuple(obj.final_time),
                   power=np.asarray(v.power_coefficient, float),
                   rate_limit=np.asarray(v.rate_limit, float),
                   initial_thrust=np.asarray(mission.initial_thrust, float),
                   waypoints=tuple(mission.waypoints), seabed=seabed,
                   altitude=0.0 if mission.seabed is None else mission.seabed.altitude,
                   keep_out=tuple(mission.keep_out), mission=mission)

    def rhs(self, chi, tau):
        """chi' = f(chi) + G tau, on any argument type the model accepts."""
        return self.model.rhs(chi, tau)


def _window(grid, mission: Mission, bounds: np.ndarray) -> SplineField | None:
    """The spline of a data set over the mission's window (docs/model.md section 2d);
    the window becomes a limit of the position (``bounds``, edited in place): a plan is
    kept where the data is.
    """
    if grid is None:
        return None
    points = [mission.initial_state[:3], mission.final_state[:3]] + [
        w.state[:3] for w in mission.waypoints]
    box = mission_box(points, bounds[:3])
    try:
        spline = fit(grid, box, grid.describe(), own_grid=grid is not mission.current_field)
    except ValueError as exc:
        key = "current.file" if grid is mission.current_field else "seabed.file"
        raise ConfigError(f"{grid.file}: {exc}", file=mission.source or None,
                          key=key) from None
    for i, a in enumerate("xyz"):
        if a in spline.axes:
            k = spline.axes.index(a)
            bounds[i] = (max(bounds[i][0], spline.lower[k]), min(bounds[i][1],
                                                                   spline.upper[k]))
    return spline


#: Rounding of |u| at zero in the power model, relative to the control's range.
POWER_EPS = 1e-3


def power_terms(u, ranges, eps: float = POWER_EPS):
    """phi(u) = (u^2 + e^2)^(3/4) - e^(3/2), e = eps * range: |u|^1.5 rounded at the
    kink, and its first two derivatives (docs/model.md section 4). Shapes follow u.

    Returns
    -------
    tuple of ndarray
        phi, dphi/du, d2phi/du2.
    """
    u = np.asarray(u, float)
    e = eps * np.asarray(ranges, float)
    q = u * u + e * e
    return (q ** 0.75 - e ** 1.5, 1.5 * u * q ** -0.25,
            1.5 * q ** -0.25 - 0.75 * u * u * q ** -1.25)
