"""Vehicle and mission configuration: YAML files in, validated records out.

This is the boundary of the program: everything past it may assume finite numbers,
the right shapes, a symmetric positive definite mass matrix and non-empty thrust
boxes. Each key is declared once in :mod:`auvplan.config.settings` (type, range, default,
unit); this module runs those declarations on the YAML data, checks the rules that tie
keys together, and builds the :class:`Vehicle` and :class:`Mission` records. Every
violation is a :class:`~auvplan.config.errors.ConfigError` whose message names the file, the
line, the key and the problem.

Units are SI and angles radians throughout (Fossen's conventions, docs/model.md).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from pydantic import ValidationError

from auvplan.config import yamlio
from auvplan.config.errors import ConfigError
from auvplan.config.fields import (
    FieldError,
    GridData,
    Origin,
    missing_in_window,
    mission_box,
    read_current,
    read_seabed,
)
from auvplan.config.settings import (
    CONTROL_NAMES,
    CONTROL_UNITS,
    DEFAULT_POWER_COEFFICIENT,
    MAX_SWITCHES,
    SOLVERS,
    STATE_NAMES,
    STATE_UNITS,
    MissionFile,
    NlpSettings,
    StppSettings,
    Thruster,
    TrackingSettings,
    VehicleFile,
    first_problem,
)

__all__ = ["CONTROL_NAMES", "CONTROL_UNITS", "DEFAULT_POWER_COEFFICIENT", "MAX_SWITCHES",
           "SOLVERS", "STATE_NAMES", "STATE_UNITS", "Mission", "NlpSettings", "Objective",
           "StppSettings", "Thruster", "Vehicle", "builtin_vehicle", "load_mission",
           "load_mission_text", "load_vehicle", "with_overrides"]

#: Largest |theta| accepted in boundary states (the Euler kinematics T(eta) are singular
#: at theta = +-pi/2).
MAX_BOUNDARY_PITCH = math.pi / 2 - 1e-3


# --------------------------------------------------------------------------- records
@dataclass(frozen=True)
class Vehicle:
    """Physical parameters of a 6-DOF AUV (Fossen's notation, SI units).

    Attributes
    ----------
    name : str
    mass : float
        m, kg.
    gravity : float
        g, m/s^2.
    buoyancy : float
        B, N (the weight is W = m g).
    inertia : ndarray, shape (3, 3)
        I_0 about the body origin, kg m^2.
    center_of_gravity, center_of_buoyancy : ndarray, shape (3,)
        r_G and r_B in the body frame, m.
    added_mass : ndarray, shape (6,)
        (X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot); M_A = -diag(added_mass).
    damping_linear, damping_quadratic : ndarray, shape (6,)
        (X_u, ..., N_r) and (X_uu, ..., N_rr), negative for dissipation.
    thrust_min, thrust_max : ndarray, shape (n_u,)
        Bounds on the controls: tau itself (n_u = 6, N and N m), or, for a vehicle with
        ``thrusters``, each thruster's force.
    thrusters : tuple of Thruster
        Empty: the controls are the six body forces and moments tau.
    power_coefficient : ndarray, shape (n_u,)
        k_j of the power model P = sum_j k_j |u_j|^1.5, W / N^1.5 (docs/model.md
        section 4; default :data:`DEFAULT_POWER_COEFFICIENT`).
    time_constant : ndarray, shape (n_u,)
        T_c of each control's first-order lag, s (docs/model.md section 2b); zeros: no
        lag, the actual thrust is the command.
    rate_limit : ndarray, shape (n_u,)
        The fastest change of each command, N/s (N m/s); inf: none.
    """

    def __post_init__(self):
        if self.power_coefficient is None:
            object.__setattr__(self, "power_coefficient", np.full(
                len(self.thrust_min), DEFAULT_POWER_COEFFICIENT))
        if self.time_constant is None:
            object.__setattr__(self, "time_constant", np.zeros(len(self.thrust_min)))
        if self.rate_limit is None:
            object.__setattr__(self, "rate_limit", np.full(len(self.thrust_min), np.inf))

    name: str
    mass: float
    gravity: float
    buoyancy: float
    inertia: np.ndarray
    center_of_gravity: np.ndarray
    center_of_buoyancy: np.ndarray
    added_mass: np.ndarray
    damping_linear: np.ndarray
    damping_quadratic: np.ndarray
    thrust_min: np.ndarray
    thrust_max: np.ndarray
    thrusters: tuple = ()
    power_coefficient: np.ndarray = None
    time_constant: np.ndarray = None
    rate_limit: np.ndarray = None

    @property
    def rate_limited(self) -> bool:
        """Whether any thruster has a finite rate limit."""
        return self.rate_limit is not None and bool(np.any(np.isfinite(self.rate_limit)))

    @property
    def lagged(self) -> bool:
        """Whether the thrust follows the command with a lag (docs/model.md s. 2b)."""
        return self.time_constant is not None and bool(np.any(self.time_constant > 0))

    @property
    def weight(self) -> float:
        """W = m g, in N."""
        return self.mass * self.gravity

    @property
    def mass_matrix(self) -> np.ndarray:
        """M = M_RB + M_A, shape (6, 6), kg and kg m^2 (docs/model.md section 2)."""
        m, r = self.mass, np.asarray(self.center_of_gravity, float)
        S = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        M_RB = np.block([[m * np.eye(3), -m * S], [m * S, np.asarray(self.inertia, float)]])
        return M_RB - np.diag(self.added_mass)

    @property
    def allocation(self) -> np.ndarray:
        """B, shape (6, n_u): tau = B u (the identity without thrusters)."""
        if not self.thrusters:
            return np.eye(6)
        return np.column_stack([t.column for t in self.thrusters])

    @property
    def control_names(self) -> tuple:
        """The names of the controls: X ... N, or the thrusters' names."""
        return tuple(t.name for t in self.thrusters) or CONTROL_NAMES

    @property
    def control_units(self) -> tuple:
        """The units of the controls: N and N m, or N per thruster."""
        if not self.thrusters:
            return CONTROL_UNITS
        return tuple("N m" if t.axis in ("K", "M", "N") else "N" for t in self.thrusters)

    def to_dict(self) -> dict:
        """The vehicle as plain data, in the vehicle-file schema (``buoyancy`` form)."""
        out = {"name": self.name, "mass": self.mass, "gravity": self.gravity,
               "buoyancy": self.buoyancy}
        for f in dataclasses.fields(self)[4:]:
            if f.name == "thrusters" or (self.thrusters and f.name.startswith("thrust_")):
                continue
            out[f.name] = np.asarray(getattr(self, f.name)).tolist()
        if self.thrusters:
            out["thrusters"] = [t.to_dict() for t in self.thrusters]
        if np.all(self.power_coefficient == self.power_coefficient[0]):
            out["power_coefficient"] = float(self.power_coefficient[0])
        if self.lagged and not any(t.time_constant for t in self.thrusters):
            tc = np.asarray(self.time_constant, float)
            out["time_constant"] = float(tc[0]) if np.all(tc == tc[0]) else tc.tolist()
        else:
            out.pop("time_constant", None)
        out.pop("rate_limit", None)
        if self.rate_limited and not any(t.rate_limit for t in self.thrusters):
            rl = np.asarray(self.rate_limit, float)
            out["rate_limit"] = float(rl[0]) if np.all(rl == rl[0]) else rl.tolist()
        return out

    def __eq__(self, other):
        if not isinstance(other, Vehicle):
            return NotImplemented
        return self.thrusters == other.thrusters and all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            for f in dataclasses.fields(self) if f.name != "thrusters")

    __hash__ = None


@dataclass(frozen=True)
class Objective:
    """What a mission minimises (mission keys ``objective`` and ``final_time``;
    docs/model.md section 4): J = time_weight T + energy_weight E.

    Attributes
    ----------
    time_weight, energy_weight : float
        ``objective: time`` is (1, 0), ``energy`` is (0, 1), ``{time: a, energy: b}``
        is (a, b) (E in J, T in s).
    final_time : tuple of float
        (lowest, highest) T, s (-inf/inf when open; equal for a fixed T). Pure energy
        needs a finite upper end.
    """

    time_weight: float = 1.0
    energy_weight: float = 0.0
    final_time: tuple = (-math.inf, math.inf)

    @property
    def is_time(self) -> bool:
        """The objective is T alone."""
        return self.energy_weight == 0.0

    def to_dict(self) -> dict:
        """The objective as mission keys (``objective``, ``final_time``)."""
        out = {}
        if self.energy_weight == 0.0 and self.time_weight == 1.0:
            out["objective"] = "time"
        elif self.time_weight == 0.0 and self.energy_weight == 1.0:
            out["objective"] = "energy"
        else:
            out["objective"] = {"time": self.time_weight, "energy": self.energy_weight}
        lo, hi = self.final_time
        if lo == hi:
            out["final_time"] = float(lo)
        elif math.isfinite(lo) or math.isfinite(hi):
            out["final_time"] = [float(lo) if math.isfinite(lo) else None,
                                 float(hi) if math.isfinite(hi) else None]
        return out


@dataclass(frozen=True)
class Waypoint:
    """A partial state a mission passes (mission key ``waypoints``; docs/missions.md,
    "Waypoints").

    Attributes
    ----------
    state : ndarray, shape (12,)
        The components given, NaN where free (SI units, radians).
    within : float
        0: pass through the given position; r > 0: within r m of it, the distance
        taken over the position components (x, y, z) given.
    """

    state: np.ndarray
    within: float = 0.0

    @property
    def given(self) -> np.ndarray:
        """Indices of the components given."""
        return np.flatnonzero(np.isfinite(self.state))

    @property
    def equal(self) -> np.ndarray:
        """Indices of the components held equal: all given ones, less the position
        components of a ``within`` waypoint.
        """
        g = self.given
        return g[g >= 3] if self.within > 0 else g

    @property
    def near(self) -> np.ndarray:
        """Indices of the position components a ``within`` waypoint measures (empty
        for one passed through).
        """
        g = self.given
        return g[g < 3] if self.within > 0 else g[:0]

    def miss(self, chi) -> float:
        """How far a state (n_x,) misses it: the largest |chi_i - w_i| over the
        components held equal and the distance beyond ``within`` (m, rad, m/s, rad/s).
        """
        chi = np.asarray(chi, float)
        out = float(np.max(np.abs(chi[self.equal] - self.state[self.equal]), initial=0.0))
        if len(self.near):
            d = float(np.linalg.norm(chi[self.near] - self.state[self.near]))
            out = max(out, d - self.within)
        return max(out, 0.0)

    def to_dict(self) -> dict:
        out = {n: float(v) for n, v in zip(STATE_NAMES, self.state) if np.isfinite(v)}
        return {**out, "within": float(self.within)} if self.within > 0 else out

    def __eq__(self, other):
        return (isinstance(other, Waypoint) and self.within == other.within
                and np.array_equal(self.state, other.state, equal_nan=True))

    __hash__ = None


@dataclass(frozen=True)
class SeabedGrid:
    """The sea floor a mission keeps clear of: z <= depth(x, y) - altitude.

    Attributes
    ----------
    grid : GridData
        The depth of the bottom, m, positive down.
    altitude : float
        The least height above it, m.
    """

    grid: GridData
    altitude: float


@dataclass(frozen=True)
class KeepOutZone:
    """A vertical cylinder kept out of: (x - x_c)^2 + (y - y_c)^2 >= r^2 for depths in
    [top, bottom] (-inf, inf: the whole water column).
    """

    x: float
    y: float
    radius: float
    top: float = -math.inf
    bottom: float = math.inf

    def inside(self, p) -> bool:
        """The position p = (x, y, z) is in the zone."""
        return bool(math.hypot(p[0] - self.x, p[1] - self.y) < self.radius
                    and self.top <= p[2] <= self.bottom)

    def to_dict(self) -> dict:
        out = {"x": self.x, "y": self.y, "radius": self.radius}
        if math.isfinite(self.top) or math.isfinite(self.bottom):
            out["z"] = [None if not math.isfinite(self.top) else self.top,
                        None if not math.isfinite(self.bottom) else self.bottom]
        return out


@dataclass(frozen=True)
class Mission:
    """A minimum-time transfer of a vehicle between two states.

    Attributes
    ----------
    name : str
        Used for default output names.
    vehicle : Vehicle
    initial_state, final_state : ndarray, shape (12,)
        chi_0 and chi_T = (eta, nu), SI units, radians.
    nlp : NlpSettings
    stpp : StppSettings
    state_bounds : ndarray, shape (12, 2)
        Lower and upper limit of each state component along the whole transfer
        (mission key ``state_bounds``; -inf / inf where open).
    objective : Objective
        What is minimised (time by default) and the final-time bounds.
    current : ndarray, shape (3,)
        v_c, the water's velocity over ground in the earth frame, m/s (mission key
        ``current``; zeros: still water). The boundary states are over ground.
    waypoints : tuple of Waypoint
        Passed in order between the boundary states, one leg each (empty: one leg).
    current_field : GridData or None
        A gridded current (mission key ``current.file``), added to ``current``.
    seabed : SeabedGrid or None
    keep_out : tuple of KeepOutZone
    origin : Origin or None
        The frame's origin on the globe (for data sets on longitude/latitude).
    start_time : str or None
        The plan's t = 0 in a data set's time (ISO 8601).
    source : str
        Where the mission came from (a path, or ``builtin:<name>``).
    inputs : tuple of str
        The files read to make it (mission, vehicle), for provenance.
    """

    name: str
    vehicle: Vehicle
    initial_state: np.ndarray
    final_state: np.ndarray
    nlp: NlpSettings = NlpSettings()
    stpp: StppSettings = StppSettings()
    source: str = ""
    inputs: tuple = ()
    state_bounds: np.ndarray = field(default_factory=lambda: open_state_bounds())
    objective: Objective = Objective()
    current: np.ndarray = field(default_factory=lambda: np.zeros(3))
    initial_thrust: np.ndarray = None
    thrust_reserve: float = 0.0
    tracking: TrackingSettings = TrackingSettings()
    waypoints: tuple = ()
    current_field: GridData | None = None
    seabed: SeabedGrid | None = None
    keep_out: tuple = ()
    origin: Origin | None = None
    start_time: str | None = None

    @property
    def legs(self) -> int:
        """Number of legs: one more than the waypoints."""
        return len(self.waypoints) + 1

    def __post_init__(self):
        if self.initial_thrust is None:
            object.__setattr__(self, "initial_thrust",
                               np.zeros(len(self.vehicle.thrust_min)))

    def to_dict(self) -> dict:
        """The resolved mission (vehicle inline) as plain data."""
        return {
            "name": self.name,
            "vehicle": self.vehicle.to_dict(),
            "initial_state": dict(zip(STATE_NAMES, map(float, self.initial_state))),
            "final_state": dict(zip(STATE_NAMES, map(float, self.final_state))),
            **({"waypoints": [w.to_dict() for w in self.waypoints]}
               if self.waypoints else {}),
            "nlp": self.nlp.to_dict(),
            "stpp": self.stpp.to_dict(),
            **({"state_bounds": bounds} if (bounds := state_bounds_to_dict(
                self.state_bounds)) else {}),
            **({} if self.objective == Objective() else self.objective.to_dict()),
            **({"current": dict(zip("xyz", map(float, self.current)))}
               if np.any(self.current) and self.current_field is None else {}),
            **({"current": {"file": str(Path(self.current_field.file).resolve()),
                            "variables": dict(zip(("east", "north", "up"),
                                                  self.current_field.variables))}}
               if self.current_field is not None else {}),
            **({"origin": {"lat": self.origin.lat, "lon": self.origin.lon}}
               if self.origin is not None else {}),
            **({"start_time": self.start_time} if self.start_time else {}),
            **({"seabed": {"file": str(Path(self.seabed.grid.file).resolve()),
                           "altitude": self.seabed.altitude,
                           "variable": self.seabed.grid.variables[0]}}
               if self.seabed is not None else {}),
            **({"keep_out": [z.to_dict() for z in self.keep_out]} if self.keep_out else {}),
            **({"initial_thrust": [float(u) for u in self.initial_thrust]}
               if np.any(self.initial_thrust) else {}),
            **({"thrust_reserve": float(self.thrust_reserve)} if self.thrust_reserve else {}),
            **({"tracking": self.tracking.to_dict()}
               if self.tracking != TrackingSettings() else {}),
        }

    def to_yaml(self) -> str:
        """The resolved mission as YAML text that :func:`load_mission_text` reads back."""
        return yaml.safe_dump(self.to_dict(), sort_keys=False, default_flow_style=None)

    def __eq__(self, other):
        if not isinstance(other, Mission):
            return NotImplemented
        return (self.name == other.name and self.vehicle == other.vehicle
                and np.array_equal(self.initial_state, other.initial_state)
                and np.array_equal(self.final_state, other.final_state)
                and np.array_equal(self.state_bounds, other.state_bounds)
                and self.objective == other.objective
                and np.array_equal(self.current, other.current)
                and np.array_equal(self.initial_thrust, other.initial_thrust)
                and self.thrust_reserve == other.thrust_reserve
                and self.tracking == other.tracking
                and _same_grid(self.current_field, other.current_field)
                and _same_grid(None if self.seabed is None else self.seabed.grid,
                               None if other.seabed is None else other.seabed.grid)
                and (self.seabed is None or self.seabed.altitude == other.seabed.altitude)
                and self.keep_out == other.keep_out and self.origin == other.origin
                and self.start_time == other.start_time
                and len(self.waypoints) == len(other.waypoints)
                and all(a == b for a, b in zip(self.waypoints, other.waypoints))
                and self.nlp == other.nlp and self.stpp == other.stpp)

    __hash__ = None


def _same_grid(a: GridData | None, b: GridData | None) -> bool:
    if a is None or b is None:
        return a is b
    return a.sha256 == b.sha256 and a.variables == b.variables


def open_state_bounds() -> np.ndarray:
    """(12, 2) limits with every side open: -inf and inf."""
    return np.tile([-np.inf, np.inf], (12, 1))


def state_bounds_to_dict(bounds) -> dict:
    """The limited components of (12, 2) state bounds as ``{name: [lo, hi]}`` (None
    for an open side), the form of the mission key ``state_bounds``.
    """
    out = {}
    for name, (lo, hi) in zip(STATE_NAMES, np.asarray(bounds, float)):
        if np.isfinite(lo) or np.isfinite(hi):
            out[name] = [float(lo) if np.isfinite(lo) else None,
                         float(hi) if np.isfinite(hi) else None]
    return out




# --------------------------------------------------------------------------- built-ins
_PAPER_MASS = 120.9091
#: The vehicle of Chyba & Haberkorn (docs/model.md section 3), as plain data.
PAPER_VEHICLE = {
    "name": "paper-auv",
    "mass": _PAPER_MASS,
    "gravity": 9.81,
    "net_buoyancy": 38.0,
    "inertia": [[6.8, 0.0, 0.0], [0.0, 7.2, 0.0], [0.0, 0.0, 9.1]],
    "center_of_gravity": [0.0, 0.0, 5.64e-4],
    "center_of_buoyancy": [0.0, 0.0, 8.1e-4],
    "added_mass": [-_PAPER_MASS / 2] * 3 + [0.0] * 3,
    "damping_linear": [0.0] * 3 + [-50.0] * 3,
    "damping_quadratic": [-150.0] * 3 + [-100.0] * 3,
    "thrust_min": [-20.0, -20.0, -20.0, -5.0, -5.0, -5.0],
    "thrust_max": [20.0, 20.0, 50.0, 5.0, 5.0, 5.0],
}
#: The reference mission (docs/model.md section 4): 5 m in x, 3 m in y, rest to rest.
PAPER_MISSION = {
    "name": "paper",
    "vehicle": "paper-auv",
    "initial_state": {},
    "final_state": {"x": 5.0, "y": 3.0},
}
BUILTIN_VEHICLES = {"paper-auv": PAPER_VEHICLE}
BUILTIN_MISSIONS = {"paper": PAPER_MISSION}



# --------------------------------------------------------------------------- loading
def _error(doc: yamlio.Document, path: tuple, problem: str) -> ConfigError:
    """The one-line error about the key at ``path`` of ``doc`` (empty: the document)."""
    return ConfigError(problem, file=doc.file, key=".".join(map(str, path)) or None,
                       line=doc.line(path))


def _declared(model, data, doc: yamlio.Document, prefix: tuple = ()):
    """``data`` validated by the declaration ``model``, or the first problem as a
    :class:`ConfigError` pointing at its line.
    """
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        path, problem = first_problem(model, exc)
        raise _error(doc, prefix + tuple(path), problem) from None


def _is_spd(a: np.ndarray) -> bool:
    if not np.allclose(a, a.T, rtol=1e-12, atol=1e-12):
        return False
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        return False
    return True


def _vehicle(doc: yamlio.Document, prefix: tuple, data, default_name: str) -> Vehicle:
    """A vehicle's keys (a file, or a mission's inline ``vehicle``) as a :class:`Vehicle`:
    the declaration, then the rules between keys.
    """
    if isinstance(data, dict) and ("vehicle" in data or "final_state" in data):
        raise _error(doc, prefix, "is a mission, not a vehicle (it has "
                     f"'{'vehicle' if 'vehicle' in data else 'final_state'}')")
    spec = _declared(VehicleFile, data, doc, prefix)

    def fail(key, problem):
        return _error(doc, prefix + tuple(key), problem)

    if (spec.net_buoyancy is None) == (spec.buoyancy is None):
        raise fail((), "give exactly one of 'net_buoyancy' (B - W, N) and 'buoyancy' (B, N)")
    buoyancy = spec.buoyancy
    if buoyancy is None:
        buoyancy = spec.mass * spec.gravity + spec.net_buoyancy
        if buoyancy < 0:
            raise fail(("net_buoyancy",), "gives a negative buoyancy B")
    inertia = np.array(spec.inertia)
    if not _is_spd(inertia):
        raise fail(("inertia",), "must be symmetric positive definite")
    lo, hi = _thrust_bounds(spec, fail)
    power = _per_control(spec.power_coefficient, lo.size, fail, "power_coefficient")
    lag, rate = _thruster_response(spec, lo.size, fail)
    vehicle = Vehicle(
        name=spec.name or default_name, mass=spec.mass, gravity=spec.gravity,
        buoyancy=float(buoyancy), inertia=inertia,
        center_of_gravity=np.array(spec.center_of_gravity),
        center_of_buoyancy=np.array(spec.center_of_buoyancy),
        added_mass=np.array(spec.added_mass), damping_linear=np.array(spec.damping_linear),
        damping_quadratic=np.array(spec.damping_quadratic), thrust_min=lo, thrust_max=hi,
        thrusters=spec.thrusters or (), power_coefficient=power, time_constant=lag,
        rate_limit=rate)
    if not _is_spd(vehicle.mass_matrix):
        raise fail(("added_mass",), "the total mass matrix M = M_RB + M_A is not "
                                    "symmetric positive definite")
    return vehicle


def _thrust_bounds(spec: VehicleFile, fail) -> tuple[np.ndarray, np.ndarray]:
    """The controls' bounds: the thrusters' (each checked) or thrust_min/thrust_max."""
    if spec.thrusters is not None:
        if spec.thrust_min is not None or spec.thrust_max is not None:
            raise fail(("thrusters",), "give either 'thrusters' or 'thrust_min' and "
                                       "'thrust_max', not both")
        names = set()
        for k, t in enumerate(spec.thrusters):
            at = ("thrusters", k)
            if t.name in names:
                raise fail(at + ("name",), f"thruster name {t.name!r} is used twice")
            names.add(t.name)
            if not t.min < t.max:
                raise fail(at + ("max",), f"max ({t.max:g}) must be larger than min "
                                          f"({t.min:g})")
            if (t.axis is not None) == (t.position is not None or t.direction is not None):
                raise fail(at, "give either 'axis' (X, Y, Z, K, M or N) or 'position' and "
                               "'direction'")
            for key in ("position", "direction") if t.axis is None else ():
                if getattr(t, key) is None:
                    raise fail(at, f"missing key '{key}'")
            if t.axis is None and not np.any(t.direction):
                raise fail(at + ("direction",), "must not be the zero vector")
        return (np.array([t.min for t in spec.thrusters]),
                np.array([t.max for t in spec.thrusters]))
    for key in ("thrust_min", "thrust_max"):
        if getattr(spec, key) is None:
            raise fail((), f"missing key '{key}' (or give 'thrusters')")
    lo, hi = np.array(spec.thrust_min), np.array(spec.thrust_max)
    bad = np.nonzero(lo >= hi)[0]
    if bad.size:
        i = int(bad[0])
        raise fail(("thrust_max", i), f"thrust_max ({hi[i]:g}) must be larger than "
                                      f"thrust_min ({lo[i]:g}) for {CONTROL_NAMES[i]}")
    return lo, hi


def _thruster_response(spec: VehicleFile, n: int, fail) -> tuple[np.ndarray, np.ndarray]:
    """The thrusters' time constants (s, 0: none) and rate limits (inf: none), given
    for the vehicle or per thruster.
    """
    lag = np.zeros(n)
    if spec.time_constant is not None:
        lag = _per_control(spec.time_constant, n, fail, "time_constant")
    thrusters = spec.thrusters or ()
    if any(t.time_constant for t in thrusters):
        if spec.time_constant is not None:
            raise fail(("time_constant",), "give it for the vehicle or per thruster, not "
                                           "both")
        missing = [t.name for t in thrusters if t.time_constant is None]
        if missing:
            raise fail(("thrusters", [t.name for t in thrusters].index(missing[0])),
                       "missing key 'time_constant' (give it for every thruster, or "
                       "for the vehicle)")
        lag = np.array([t.time_constant for t in thrusters])
    rate = np.full(n, np.inf)
    if spec.rate_limit is not None:
        rate = _per_control(spec.rate_limit, n, fail, "rate_limit")
    if any(t.rate_limit for t in thrusters):
        if spec.rate_limit is not None:
            raise fail(("rate_limit",), "give it for the vehicle or per thruster, not both")
        rate = np.array([t.rate_limit or np.inf for t in thrusters])
    return lag, rate


def _per_control(values, n: int, fail, key) -> np.ndarray:
    """A key of one value for every control or one per control, as (n,)."""
    out = np.array(values, float)
    if out.size == 1:
        return np.full(n, out[0])
    if out.size != n:
        raise fail((key,), f"must have {n} entries (one per control), not {out.size}")
    return out


def load_vehicle(path) -> Vehicle:
    """Load and validate a vehicle file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Vehicle
    """
    path = Path(path)
    doc = yamlio.load(path)
    if doc.data is None:
        raise ConfigError("file is empty", file=str(path))
    return _vehicle(doc, (), doc.data, path.stem)


def builtin_vehicle(name: str) -> Vehicle:
    """The built-in vehicle ``name`` (see :data:`BUILTIN_VEHICLES`)."""
    doc = yamlio.Document(BUILTIN_VEHICLES[name], {}, f"builtin:{name}")
    return _vehicle(doc, (), doc.data, name)


def load_mission(path=None) -> Mission:
    """Load and validate a mission file, or the built-in paper mission.

    Parameters
    ----------
    path : str or Path, optional
        A mission YAML file, or the name of a built-in mission (``paper``).
        ``None`` gives the built-in paper mission.

    Returns
    -------
    Mission

    Raises
    ------
    ConfigError
        With the file, line, key and problem in its message.
    """
    if path is None:
        path = "paper"
    if str(path) in BUILTIN_MISSIONS and not Path(path).exists():
        name = str(path)
        doc = yamlio.Document(BUILTIN_MISSIONS[name], {}, f"builtin:{name}")
        return _mission(doc, base=None, default_name=name)
    path = Path(path)
    return _mission(yamlio.load(path), base=path.parent, default_name=path.stem)


def load_mission_text(text: str, file: str = "<text>") -> Mission:
    """Validate a mission given as YAML text (e.g. the copy stored in a result file).

    A relative vehicle path is resolved against the working directory.
    """
    mission = _mission(yamlio.parse(text, file), base=Path("."), default_name="mission")
    return dataclasses.replace(mission, inputs=())  # not read from a file of its own


def _mission(doc: yamlio.Document, base: Path | None, default_name: str) -> Mission:
    if doc.data is None:
        raise ConfigError("file is empty", file=doc.file)
    if isinstance(doc.data, dict) and "vehicle" not in doc.data and "mass" in doc.data:
        raise _error(doc, (), "is a vehicle, not a mission (give the mission that names "
                              "it under 'vehicle')")
    spec = _declared(MissionFile, doc.data, doc)
    vehicle, vehicle_file = _mission_vehicle(doc, spec.vehicle, base)
    inputs = tuple(f for f in (None if doc.file.startswith(("builtin:", "<")) else doc.file,
                               vehicle_file) if f)
    chi0, chiT = (np.array([getattr(state, n) for n in STATE_NAMES])
                  for state in (spec.initial_state, spec.final_state))
    for key, state in (("initial_state", chi0), ("final_state", chiT)):
        if abs(state[4]) >= MAX_BOUNDARY_PITCH:
            raise _error(doc, (key, "theta"), f"pitch {state[4]:g} rad is at or too near "
                         "+-pi/2, where the Euler angle kinematics are singular")
    bounds = _state_bounds(doc, spec, chi0, chiT)
    waypoints = _waypoints(doc, spec, bounds)
    _check_legs(doc, spec, len(waypoints) + 1)
    ocean = _ocean(doc, spec, base, [chi0, chiT] + [w.state for w in waypoints], bounds)
    inputs += tuple(g.file for g in (ocean.get("current_field"),
                                     getattr(ocean.get("seabed"), "grid", None)) if g)
    return Mission(
        name=spec.name or default_name, vehicle=vehicle, initial_state=chi0,
        final_state=chiT, state_bounds=bounds, waypoints=waypoints,
        objective=_objective(doc, spec), nlp=spec.nlp, stpp=spec.stpp, source=doc.file,
        inputs=inputs, current=np.array([spec.current.x, spec.current.y, spec.current.z]),
        initial_thrust=_initial_thrust(doc, spec, vehicle),
        thrust_reserve=float(spec.thrust_reserve), tracking=spec.tracking, **ocean)


def _data_path(value: str, base: Path | None) -> Path:
    path = Path(value)
    return path if path.is_absolute() or base is None else base / path


def _ocean(doc: yamlio.Document, spec: MissionFile, base: Path | None, states,
           bounds) -> dict:
    """The mission keys of the ocean: a gridded current, the seabed, keep-out zones,
    and the origin and start time that place the data sets (docs/missions.md, "The
    ocean"). Each data set is read here; a problem with it is one line on its key.
    """
    origin = None if spec.origin is None else Origin(spec.origin.lat, spec.origin.lon)
    start = None
    if spec.start_time is not None:
        try:
            start = np.datetime64(spec.start_time.rstrip("Z"), "ns")
        except ValueError:
            raise _error(doc, ("start_time",), f"'{spec.start_time}' is not an ISO 8601 "
                                               "time (e.g. 2026-03-01T06:00:00)") from None
    points = np.array([s[:3] for s in states], float)
    box = mission_box(points, np.asarray(bounds, float)[:3])
    out: dict = {"origin": origin, "start_time": spec.start_time}
    if spec.current.file is not None:
        v = spec.current.variables
        names = {} if v is None else {k: getattr(v, k) for k in ("east", "north", "up")
                                      if getattr(v, k) is not None}
        try:
            grid = read_current(_data_path(spec.current.file, base), names, origin, start)
        except FieldError as exc:
            raise _error(doc, ("current", "file"), str(exc)) from None
        _inside(doc, ("current", "file"), grid, points)
        if problem := missing_in_window(grid, box):
            raise _error(doc, ("current", "file"), f"'{grid.file}': {problem}")
        out["current_field"] = grid
    if spec.seabed is not None:
        try:
            grid = read_seabed(_data_path(spec.seabed.file, base), spec.seabed.variable,
                               origin)
        except FieldError as exc:
            raise _error(doc, ("seabed", "file"), str(exc)) from None
        _inside(doc, ("seabed", "file"), grid, points)
        if problem := missing_in_window(grid, box):
            raise _error(doc, ("seabed", "file"), f"'{grid.file}': {problem}")
        _above_seabed(doc, grid, float(spec.seabed.altitude), points)
        out["seabed"] = SeabedGrid(grid, float(spec.seabed.altitude))
    zones = []
    for k, z in enumerate(spec.keep_out or ()):
        top, bottom = (-math.inf, math.inf) if z.z is None else (
            -math.inf if z.z[0] is None else z.z[0], math.inf if z.z[1] is None else z.z[1])
        if not top < bottom:
            raise _error(doc, ("keep_out", k, "z"), f"the top {top:g} must be above the "
                                                    f"bottom {bottom:g}")
        zone = KeepOutZone(float(z.x), float(z.y), float(z.radius), top, bottom)
        for name, p in zip(_POINT_NAMES(len(points)), points):
            if np.all(np.isfinite(p)) and zone.inside(p):
                raise _error(doc, ("keep_out", k), f"the {name} at ({p[0]:g}, {p[1]:g}, "
                                                   f"{p[2]:g}) m is inside this zone")
        zones.append(zone)
    out["keep_out"] = tuple(zones)
    return out


def _POINT_NAMES(n: int) -> list:
    return ["initial state", "final state"] + [f"waypoint {k}" for k in range(n - 2)]


def _inside(doc: yamlio.Document, key: tuple, grid: GridData, points) -> None:
    """The mission's boundary states and waypoints lie within the data's extent."""
    index = {"x": 0, "y": 1, "z": 2}
    for name, p in zip(_POINT_NAMES(len(points)), points):
        for a, (lo, hi) in grid.extent().items():
            if a not in index or not np.isfinite(p[index[a]]):
                continue
            if not lo <= p[index[a]] <= hi:
                raise _error(doc, key, f"the {name} has {a} = {p[index[a]]:g} m, outside "
                                       f"the data's extent {a} in [{lo:g}, {hi:g}] m "
                                       f"({grid.file})")


def _above_seabed(doc: yamlio.Document, grid: GridData, altitude: float, points) -> None:
    """The boundary states and waypoints keep the altitude (the grid interpolated
    linearly; the plan holds the spline of docs/model.md section 2d).
    """
    from scipy.interpolate import RegularGridInterpolator

    index = {"x": 0, "y": 1}
    for name, p in zip(_POINT_NAMES(len(points)), points):
        if not np.all(np.isfinite(p)):
            continue
        depth = (float(grid.values[0]) if not grid.axes else float(
            RegularGridInterpolator(grid.coords, grid.values[0])(
                [p[index[a]] for a in grid.axes])[0]))
        if p[2] > depth - altitude:
            raise _error(doc, ("seabed", "altitude"),
                         f"the {name} at z = {p[2]:g} m is below the seabed's "
                         f"{depth:g} m less the altitude {altitude:g} m")


def _waypoints(doc: yamlio.Document, spec: MissionFile, bounds) -> tuple:
    """The mission key ``waypoints`` as :class:`Waypoint` records, each checked against
    the state limits and the pitch singularity.
    """
    out = []
    for k, w in enumerate(spec.waypoints or ()):
        state = np.array([np.nan if getattr(w, n) is None else getattr(w, n)
                          for n in STATE_NAMES], float)
        if np.isfinite(state[4]) and abs(state[4]) >= MAX_BOUNDARY_PITCH:
            raise _error(doc, ("waypoints", k, "theta"),
                         f"pitch {state[4]:g} rad is at or too near +-pi/2, where the "
                         "Euler angle kinematics are singular")
        for i in np.flatnonzero(np.isfinite(state)):
            lo, hi = bounds[i]
            if not lo <= state[i] <= hi and not (i < 3 and w.within):
                raise _error(doc, ("waypoints", k, STATE_NAMES[i]),
                             f"{state[i]:g} is outside the state limits [{lo:g}, {hi:g}]")
        out.append(Waypoint(state, float(w.within or 0.0)))
    return tuple(out)


def _check_legs(doc: yamlio.Document, spec: MissionFile, legs: int) -> None:
    """Rules of a mission with waypoints: ``stpp.leg_switches`` has one entry per leg."""
    per_leg = spec.stpp.leg_switches
    if per_leg is not None and len(per_leg) != legs:
        raise _error(doc, ("stpp", "leg_switches"),
                     f"must have {legs} entries (one per leg), not {len(per_leg)}")


def _initial_thrust(doc: yamlio.Document, spec: MissionFile, vehicle: Vehicle) -> np.ndarray:
    """The mission key ``initial_thrust``: one value per control, within its bounds, for
    a vehicle with a thruster lag.
    """
    n = len(vehicle.thrust_min)
    if spec.initial_thrust is None:
        return np.zeros(n)
    u0 = np.array(spec.initial_thrust, float)
    if not vehicle.lagged and not vehicle.rate_limited:
        raise _error(doc, ("initial_thrust",), "needs a vehicle with a thruster lag or a "
                                               "rate limit (vehicle key time_constant or "
                                               "rate_limit)")
    if u0.size != n:
        raise _error(doc, ("initial_thrust",), f"must have {n} entries (one per control), "
                                               f"not {u0.size}")
    bad = np.flatnonzero((u0 < vehicle.thrust_min) | (u0 > vehicle.thrust_max))
    if bad.size:
        j = int(bad[0])
        raise _error(doc, ("initial_thrust", j),
                     f"{vehicle.control_names[j]} = {u0[j]:g} is outside its bounds "
                     f"[{vehicle.thrust_min[j]:g}, {vehicle.thrust_max[j]:g}]")
    return u0


def _objective(doc: yamlio.Document, spec: MissionFile) -> Objective:
    """The mission keys ``objective`` and ``final_time`` as an :class:`Objective`."""
    a, b = spec.objective.time, spec.objective.energy
    if a == 0 and b == 0:
        raise _error(doc, ("objective",), "the weights of time and energy are both 0")
    lo, hi = spec.final_time or (None, None)
    lo = -math.inf if lo is None else lo
    hi = math.inf if hi is None else hi
    if lo > hi:
        raise _error(doc, ("final_time",), f"the lower end {lo:g} must be below the upper "
                                           f"end {hi:g}")
    if a == 0 and not math.isfinite(hi):
        raise _error(doc, ("objective",), "energy alone needs a final time: give "
                                          "'final_time: T' or an upper bound [null, T]")
    return Objective(float(a), float(b), (lo, hi))


def _state_bounds(doc: yamlio.Document, spec: MissionFile, chi0, chiT) -> np.ndarray:
    """The mission key ``state_bounds`` as (12, 2) limits, checked against the boundary
    states.
    """
    bounds = open_state_bounds()
    if spec.state_bounds is None:
        return bounds
    for i, name in enumerate(STATE_NAMES):
        pair = getattr(spec.state_bounds, name)
        if pair is None:
            continue
        bounds[i] = [-np.inf if pair[0] is None else pair[0],
                     np.inf if pair[1] is None else pair[1]]
        lo, hi = bounds[i]
        at = ("state_bounds", name)
        if not lo < hi:
            raise _error(doc, at, f"the lower limit {lo:g} must be below the upper limit "
                                  f"{hi:g}")
        for key, state in (("initial_state", chi0), ("final_state", chiT)):
            if not lo <= state[i] <= hi:
                raise _error(doc, at, f"the {key.replace('_', ' ')} has {name} = "
                                      f"{state[i]:g}, outside [{lo:g}, {hi:g}]")
    return bounds


def _mission_vehicle(doc: yamlio.Document, value, base: Path | None) -> tuple:
    """(Vehicle, the vehicle file's path or None) of a mission's ``vehicle`` key."""
    if isinstance(value, dict):
        return _vehicle(doc, ("vehicle",), value, "vehicle"), None
    if value in BUILTIN_VEHICLES:
        return builtin_vehicle(value), None
    path = Path(value)
    if not path.is_absolute() and base is not None:
        path = base / path
    if not path.exists():
        raise _error(doc, ("vehicle",), f"vehicle file '{path}' does not exist (and "
                                        f"'{value}' is not a built-in vehicle)")
    return load_vehicle(path), str(path)


def with_overrides(settings, **changes):
    """``settings`` (a declared section) with the non-``None`` entries of ``changes``
    replaced, checked by the same declaration as the file's keys.

    The command line uses this so that its options override the file's settings.

    Raises
    ------
    ConfigError
        When a changed value breaks its declaration (e.g. ``switches=0``).
    """
    changes = {k: v for k, v in changes.items() if v is not None}
    if not changes:
        return settings
    model = type(settings)
    try:
        return model.model_validate({**settings.model_dump(exclude_none=True), **changes})
    except ValidationError as exc:
        path, problem = first_problem(model, exc)
        raise ConfigError(problem, key=".".join(map(str, path)) or None) from None
