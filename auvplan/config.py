"""Vehicle and mission configuration: YAML files in, validated dataclasses out.

This is the boundary of the program: everything past it may assume finite numbers,
the right shapes, a symmetric positive definite mass matrix and non-empty thrust
boxes. Every violation is a :class:`~auvplan.errors.ConfigError` whose message names
the file, the line, the key and the problem.

Units are SI and angles radians throughout (Fossen's conventions, see README).
"""
from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from . import yamlio
from .errors import ConfigError

#: Names of the 12 state components, in the order of chi = (eta, nu).
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
#: Names of the 6 thrust components tau = (X, Y, Z, K, M, N).
CONTROL_NAMES = ("X", "Y", "Z", "K", "M", "N")
STATE_UNITS = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s",
               "rad/s")
CONTROL_UNITS = ("N", "N", "N", "N m", "N m", "N m")
#: Largest |theta| accepted in boundary states (the Euler kinematics T(eta) are singular
#: at theta = +-pi/2).
MAX_BOUNDARY_PITCH = math.pi / 2 - 1e-3


# --------------------------------------------------------------------------- vehicle
@dataclass(frozen=True)
class Thruster:
    """One actuator of a vehicle (vehicle key ``thrusters``; docs/model.md section 2).

    Either a propeller at ``position`` pushing along ``direction`` (body frame), whose
    force d u and moment (r x d) u enter tau, or, with ``axis``, an idealised pure
    body force or moment (the paper's actuators).

    Attributes
    ----------
    name : str
    min, max : float
        Bounds on its force u, N (N m for an axis K, M or N).
    axis : str
        One of X, Y, Z, K, M, N, or "" for a propeller.
    position, direction : tuple of float
        r (m) and the direction d (normalised where used) in the body frame; empty for
        an axis.
    """

    name: str
    min: float
    max: float
    axis: str = ""
    position: tuple = ()
    direction: tuple = ()

    @property
    def column(self) -> np.ndarray:
        """Its column of the allocation B (tau = B u), shape (6,)."""
        if self.axis:
            return np.eye(6)[CONTROL_NAMES.index(self.axis)]
        d = np.asarray(self.direction, float)
        d = d / np.linalg.norm(d)
        return np.concatenate([d, np.cross(np.asarray(self.position, float), d)])

    def to_dict(self) -> dict:
        out = {"name": self.name}
        if self.axis:
            out["axis"] = self.axis
        else:
            out["position"] = list(self.position)
            out["direction"] = list(self.direction)
        out.update(min=self.min, max=self.max)
        return out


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
    """

    def __post_init__(self):
        if self.power_coefficient is None:
            object.__setattr__(self, "power_coefficient", np.full(
                len(self.thrust_min), DEFAULT_POWER_COEFFICIENT))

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

    @property
    def weight(self) -> float:
        """W = m g, in N."""
        return self.mass * self.gravity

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
        return out

    def __eq__(self, other):
        if not isinstance(other, Vehicle):
            return NotImplemented
        return self.thrusters == other.thrusters and all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name))
            for f in dataclasses.fields(self) if f.name != "thrusters")

    __hash__ = None


# --------------------------------------------------------------------------- settings
SOLVERS = ("casadi", "casadi-map", "ipopt")
#: The largest number of switching times of STPP_p (p + 1 arcs).
MAX_SWITCHES = 50


@dataclass(frozen=True)
class NlpSettings:
    """Settings of the discretised NLP (mission key ``nlp``).

    Attributes
    ----------
    refine : tuple of int or None
        Grid sizes N solved in turn, each warm-started from the previous one. None
        (the default, or ``refine: auto``): chosen from the vehicle's fastest mode and
        refined until ``accuracy`` and ``flight_tolerance`` hold
        (:mod:`auvplan.nlp.method`).
    solver : {"casadi-map", "casadi", "ipopt"}
        Ipopt backend (:mod:`auvplan.nlp.backends`, :mod:`auvplan.nlp.mapped`).
    initial_times : tuple of float
        Final-time guesses (s) of the cold starts on the first grid; the best
        converged one is kept. Empty: multiples of a physical time scale
        (:func:`auvplan.nlp.method.time_scale`).
    tol : float
        Ipopt's ``tol``.
    max_iter : int
        Ipopt's ``max_iter``, per grid level.
    time_limit : float or None
        Wall-clock limit per Ipopt solve, s.
    ipopt : dict
        Further Ipopt options, passed through unchanged.
    margin : float or None
        Fraction of Heun's stability bound h |lambda| <= 2 a grid may use (None:
        :data:`auvplan.grid.DEFAULT_MARGIN`, 0.75).
    accuracy : float
        Automatic grids: the estimated relative error in T to reach.
    flight_tolerance : float
        Automatic grids: the largest terminal error of the control flown with DOP853
        (``auvplan verify``'s default for the NLP, 1e-2, with a 20 % margin).
    max_nodes : int
        Automatic grids: the largest N.
    start_max_iter : int
        Ipopt iterations per cold start on the first grid.
    jobs : int
        Processes solving the cold starts of the first grid in parallel (0: one per
        CPU core). The result does not depend on it.
    smoothing : float
        Weight of the control-variation term on every warm-started level, relative to
        the previous level's T: rho = smoothing * T (docs/model.md section 5; 0: the
        objective is T alone). The cold level is solved without it.
    """

    refine: tuple | None = None
    solver: str = "casadi-map"
    initial_times: tuple = ()
    tol: float = 1e-8
    max_iter: int = 3000
    time_limit: float | None = None
    ipopt: dict = field(default_factory=dict)
    margin: float | None = None
    accuracy: float = 1e-3
    flight_tolerance: float = 8e-3
    max_nodes: int = 16000
    start_max_iter: int = 300
    jobs: int = 0
    smoothing: float = 5e-6


@dataclass(frozen=True)
class StppSettings:
    """Settings of the switching-time parameterisation (mission key ``stpp``).

    Attributes
    ----------
    switches : int
        p, the number of switching times (p + 1 arcs).
    starts : int
        Number of deterministic multi-starts (measured on the paper and survey
        missions, p = 1..5: 4 starts find the same optima as 6).
    ramp : float
        Duration of the linear thrust ramps at the junctions, s (0: jumps).
    rtol, atol : float
        DOP853 tolerances of every arc.
    tol : float
        Ipopt's ``tol``.
    search_rtol : float
        DOP853 rtol of a start's search phase (atol scaled with it: ``atol
        search_rtol / rtol``); the search's optimum is polished at ``rtol`` and
        ``atol`` from its primal-dual point (docs/methods.md, "Search and polish").
        Not above ``rtol``: one phase at ``rtol``.
    search_tol : float
        Ipopt's ``tol`` and ``constr_viol_tol`` of the search phase.
    max_iter : int
        Ipopt's ``max_iter`` per start and phase (converged starts took 13 to 75 iterations in
        every measured run; a start that needs more is reported as not converged).
    seed : int
        Seed of the perturbed starts.
    warm_nodes : int or None
        Grid of the internal NLP used for the warm start when no NLP result is given
        (None: the first stable grid of the automatic NLP).
    jobs : int
        Processes solving the starts in parallel (0: one per CPU core). The result does
        not depend on it.
    path_samples : int
        M: points inside every constant arc where the mission's state limits are
        enforced (docs/methods.md, "State limits"); doubled, at most twice, when the
        dense re-flight breaks a limit by more than 1e-3 between them.
    """

    switches: int = 3
    starts: int = 4
    ramp: float = 0.0
    rtol: float = 1e-11
    atol: float = 1e-12
    tol: float = 1e-9
    search_rtol: float = 1e-8
    search_tol: float = 1e-6
    max_iter: int = 100
    seed: int = 0
    warm_nodes: int | None = None
    jobs: int = 0
    path_samples: int = 16


# --------------------------------------------------------------------------- mission
#: Default power coefficient of a thruster, W / N^1.5: ideal momentum theory,
#: P = |u|^1.5 / sqrt(2 rho A), for a 0.1 m propeller disc in sea water (rho = 1025).
DEFAULT_POWER_COEFFICIENT = 0.249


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
        return self.energy_weight == 0.0

    def to_dict(self) -> dict:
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

    def to_dict(self) -> dict:
        """The resolved mission (vehicle inline) as plain data."""
        return {
            "name": self.name,
            "vehicle": self.vehicle.to_dict(),
            "initial_state": dict(zip(STATE_NAMES, map(float, self.initial_state))),
            "final_state": dict(zip(STATE_NAMES, map(float, self.final_state))),
            "nlp": _settings_to_dict(self.nlp),
            "stpp": _settings_to_dict(self.stpp),
            **({"state_bounds": bounds} if (bounds := state_bounds_to_dict(
                self.state_bounds)) else {}),
            **({} if self.objective == Objective() else self.objective.to_dict()),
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
                and self.nlp == other.nlp and self.stpp == other.stpp)

    __hash__ = None


def open_state_bounds() -> np.ndarray:
    """(12, 2) limits with every side open: -inf and inf."""
    return np.tile([-np.inf, np.inf], (12, 1))


def state_bounds_to_dict(bounds) -> dict:
    """The limited components of (12, 2) state bounds as ``{name: [lo, hi]}`` (None
    for an open side), the form of the mission key ``state_bounds``."""
    out = {}
    for name, (lo, hi) in zip(STATE_NAMES, np.asarray(bounds, float)):
        if np.isfinite(lo) or np.isfinite(hi):
            out[name] = [float(lo) if np.isfinite(lo) else None,
                         float(hi) if np.isfinite(hi) else None]
    return out


def _settings_to_dict(settings) -> dict:
    out = {}
    for f in dataclasses.fields(settings):
        v = getattr(settings, f.name)
        if v is not None:  # None means "not set"; leaving it out keeps the text loadable
            out[f.name] = list(v) if isinstance(v, tuple) else v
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


# --------------------------------------------------------------------------- checking
class _Checker:
    """Reads typed values out of a :class:`~auvplan.yamlio.Document` subtree."""

    def __init__(self, doc: yamlio.Document, path: tuple = ()):
        self.doc, self.path = doc, tuple(path)

    def error(self, key, problem):
        path = self.path + ((key,) if key is not None else ())
        return ConfigError(problem, file=self.doc.file,
                           key=".".join(str(p) for p in path) or None,
                           line=self.doc.line(path))

    def mapping(self, data, allowed, required=()):
        if not isinstance(data, dict):
            raise self.error(None, f"must be a mapping, not {_kind(data)}")
        for key in data:
            if key not in allowed:
                close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise self.error(key, f"unknown key{hint}")
        for key in required:
            if key not in data:
                raise self.error(None, f"missing required key '{key}'")
        return data

    def sub(self, key):
        return _Checker(self.doc, self.path + (key,))

    def number(self, data, key, *, positive=False, nonnegative=False):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"must be a number, not {_kind(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, not {value}")
        if positive and value <= 0:
            raise self.error(key, f"must be positive, not {value:g}")
        if nonnegative and value < 0:
            raise self.error(key, f"must not be negative, not {value:g}")
        return value

    def integer(self, data, key, *, minimum=None, maximum=None):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"must be a whole number, not {_kind(value)}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be at least {minimum}, not {value}")
        if maximum is not None and value > maximum:
            raise self.error(key, f"must be at most {maximum}, not {value}")
        return value

    def vector(self, data, key, n):
        value = data[key]
        if not isinstance(value, list):
            raise self.error(key, f"must be a list of {n} numbers, not {_kind(value)}")
        if len(value) != n:
            raise self.error(key, f"must have {n} entries, not {len(value)}")
        sub = self.sub(key)
        return np.array([sub.number(value, i) for i in range(n)])

    def matrix(self, data, key, n):
        value = data[key]
        if not isinstance(value, list) or len(value) != n:
            raise self.error(key, f"must be a {n}x{n} matrix (a list of {n} rows)")
        sub = self.sub(key)
        return np.array([sub.vector(value, i, n) for i in range(n)])

    def string(self, data, key):
        value = data[key]
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, f"must be a non-empty string, not {_kind(value)}")
        return value


def _kind(value) -> str:
    if value is None:
        return "empty"
    if isinstance(value, bool):
        return f"a boolean ({value})"
    if isinstance(value, str):
        return f"a string ({value!r})" if len(value) < 30 else "a string"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return f"{type(value).__name__} ({value!r})"


def _is_spd(a: np.ndarray) -> bool:
    if not np.allclose(a, a.T, rtol=1e-12, atol=1e-12):
        return False
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        return False
    return True


_VEHICLE_KEYS = ("name", "mass", "gravity", "net_buoyancy", "buoyancy", "inertia",
                 "center_of_gravity", "center_of_buoyancy", "added_mass", "damping_linear",
                 "damping_quadratic", "thrust_min", "thrust_max", "thrusters",
                 "power_coefficient", "description")
_VEHICLE_REQUIRED = ("mass", "inertia", "center_of_gravity", "center_of_buoyancy",
                     "added_mass", "damping_linear", "damping_quadratic")
_THRUSTER_KEYS = ("name", "axis", "position", "direction", "min", "max")


def _vehicle(chk: _Checker, data, default_name: str) -> Vehicle:
    if isinstance(data, dict) and ("vehicle" in data or "final_state" in data):
        raise chk.error(None, "is a mission, not a vehicle (it has "
                              f"'{'vehicle' if 'vehicle' in data else 'final_state'}')")
    chk.mapping(data, _VEHICLE_KEYS, _VEHICLE_REQUIRED)
    name = chk.string(data, "name") if "name" in data else default_name
    if "description" in data:
        chk.string(data, "description")
    mass = chk.number(data, "mass", positive=True)
    gravity = chk.number(data, "gravity", positive=True) if "gravity" in data else 9.81
    if ("net_buoyancy" in data) == ("buoyancy" in data):
        raise chk.error(None, "give exactly one of 'net_buoyancy' (B - W, N) and "
                              "'buoyancy' (B, N)")
    if "buoyancy" in data:
        buoyancy = chk.number(data, "buoyancy", nonnegative=True)
    else:
        buoyancy = mass * gravity + chk.number(data, "net_buoyancy")
        if buoyancy < 0:
            raise chk.error("net_buoyancy", "gives a negative buoyancy B")
    inertia = chk.matrix(data, "inertia", 3)
    if not _is_spd(inertia):
        raise chk.error("inertia", "must be symmetric positive definite")
    vec = {k: chk.vector(data, k, 3) for k in ("center_of_gravity", "center_of_buoyancy")}
    vec.update({k: chk.vector(data, k, 6) for k in ("added_mass", "damping_linear",
                                                    "damping_quadratic")})
    thrusters = ()
    if "thrusters" in data:
        if "thrust_min" in data or "thrust_max" in data:
            raise chk.error("thrusters", "give either 'thrusters' or 'thrust_min' and "
                                         "'thrust_max', not both")
        thrusters = _thrusters(chk, data)
        vec["thrust_min"] = np.array([t.min for t in thrusters])
        vec["thrust_max"] = np.array([t.max for t in thrusters])
    else:
        for key in ("thrust_min", "thrust_max"):
            if key not in data:
                raise chk.error(None, f"missing key '{key}' (or give 'thrusters')")
        vec.update({k: chk.vector(data, k, 6) for k in ("thrust_min", "thrust_max")})
    for key in ("damping_linear", "damping_quadratic"):
        if np.any(vec[key] > 0):
            i = int(np.argmax(vec[key] > 0))
            raise chk.sub(key).error(i, "damping coefficients must not be positive "
                                        "(negative values dissipate energy)")
    bad = np.nonzero(vec["thrust_min"] >= vec["thrust_max"])[0]
    if bad.size:
        i = int(bad[0])
        raise chk.sub("thrust_max").error(
            i, f"thrust_max ({vec['thrust_max'][i]:g}) must be larger than thrust_min "
               f"({vec['thrust_min'][i]:g}) for {CONTROL_NAMES[i]}")
    n_u = len(vec["thrust_min"])
    if "power_coefficient" in data:
        pc = data["power_coefficient"]
        if isinstance(pc, list):
            power = chk.vector(data, "power_coefficient", n_u)
            if np.any(power < 0):
                raise chk.error("power_coefficient", "must not be negative")
        else:
            power = np.full(n_u, chk.number(data, "power_coefficient", nonnegative=True))
    else:
        power = np.full(n_u, DEFAULT_POWER_COEFFICIENT)
    vehicle = Vehicle(name=name, mass=mass, gravity=gravity, buoyancy=buoyancy,
                      inertia=inertia, thrusters=thrusters, power_coefficient=power, **vec)
    from .model import VehicleModel  # the mass matrix is the model's business

    if not _is_spd(VehicleModel(vehicle).M):
        raise chk.error("added_mass", "the total mass matrix M = M_RB + M_A is not "
                                      "symmetric positive definite")
    return vehicle


def _thrusters(chk: _Checker, data) -> tuple:
    """The vehicle key ``thrusters``: a list of propellers ({name, position, direction,
    min, max}) or idealised axes ({name, axis, min, max})."""
    value = data["thrusters"]
    if not isinstance(value, list) or not value:
        raise chk.error("thrusters", f"must be a non-empty list of thrusters, not "
                                     f"{_kind(value)}")
    sub = chk.sub("thrusters")
    out, names = [], set()
    for k, item in enumerate(value):
        one = sub.sub(k)
        one.mapping(item, _THRUSTER_KEYS, ("name", "min", "max"))
        name = one.string(item, "name")
        if name in names:
            raise one.error("name", f"thruster name {name!r} is used twice")
        names.add(name)
        lo, hi = one.number(item, "min"), one.number(item, "max")
        if not lo < hi:
            raise one.error("max", f"max ({hi:g}) must be larger than min ({lo:g})")
        if ("axis" in item) == ("position" in item or "direction" in item):
            raise one.error(None, "give either 'axis' (X, Y, Z, K, M or N) or "
                                  "'position' and 'direction'")
        if "axis" in item:
            axis = one.string(item, "axis")
            if axis not in CONTROL_NAMES:
                raise one.error("axis", f"must be one of {', '.join(CONTROL_NAMES)}, "
                                        f"not {axis!r}")
            out.append(Thruster(name, lo, hi, axis=axis))
            continue
        for key in ("position", "direction"):
            if key not in item:
                raise one.error(None, f"missing key '{key}'")
        r, d = one.vector(item, "position", 3), one.vector(item, "direction", 3)
        norm = float(np.linalg.norm(d))
        if norm == 0:
            raise one.error("direction", "must not be the zero vector")
        out.append(Thruster(name, lo, hi, position=tuple(map(float, r)),
                            direction=tuple(map(float, d))))
    return tuple(out)


def _state(chk: _Checker, data, key) -> np.ndarray:
    value = data.get(key, {})
    sub = chk.sub(key)
    if value is None:
        value = {}
    sub.mapping(value, STATE_NAMES)
    state = np.zeros(12)
    for i, name in enumerate(STATE_NAMES):
        if name in value:
            state[i] = sub.number(value, name)
    if abs(state[4]) >= MAX_BOUNDARY_PITCH:
        raise sub.error("theta", f"pitch {state[4]:g} rad is at or too near +-pi/2, where "
                                 "the Euler angle kinematics are singular")
    return state


_NLP_KEYS = ("nodes", "refine", "solver", "initial_times", "tol", "max_iter", "time_limit",
             "ipopt", "margin", "accuracy", "flight_tolerance", "max_nodes",
             "start_max_iter", "jobs", "smoothing")


def _nlp_settings(chk: _Checker, data) -> NlpSettings:
    if data is None:
        data = {}
    chk.mapping(data, _NLP_KEYS)
    kw = {}
    if "nodes" in data and "refine" in data:
        raise chk.error("nodes", "give either 'nodes' or 'refine', not both")
    if "nodes" in data:
        kw["refine"] = (chk.integer(data, "nodes", minimum=2, maximum=100_000),)
    if "refine" in data and data["refine"] != "auto":
        kw["refine"] = _int_list(chk, data, "refine")
    if "margin" in data:
        kw["margin"] = chk.number(data, "margin", positive=True)
        if kw["margin"] > 1:
            raise chk.error("margin", f"must be at most 1 (the stability bound itself), "
                                      f"not {kw['margin']:g}")
    for key in ("accuracy", "flight_tolerance"):
        if key in data:
            kw[key] = chk.number(data, key, positive=True)
    if "smoothing" in data:
        kw["smoothing"] = chk.number(data, "smoothing", nonnegative=True)
    if "max_nodes" in data:
        kw["max_nodes"] = chk.integer(data, "max_nodes", minimum=2, maximum=1_000_000)
    if "start_max_iter" in data:
        kw["start_max_iter"] = chk.integer(data, "start_max_iter", minimum=1)
    if "jobs" in data:
        kw["jobs"] = chk.integer(data, "jobs", minimum=0)
    if "solver" in data:
        solver = chk.string(data, "solver")
        if solver not in SOLVERS:
            raise chk.error("solver", f"must be one of {', '.join(SOLVERS)}, not {solver!r}")
        kw["solver"] = solver
    if "initial_times" in data:
        times = data["initial_times"]
        if not isinstance(times, list):
            raise chk.error("initial_times", "must be a list of times in s (empty: "
                                             "automatic)")
        sub = chk.sub("initial_times")
        kw["initial_times"] = tuple(sub.number(times, i, positive=True)
                                    for i in range(len(times)))
    if "tol" in data:
        kw["tol"] = chk.number(data, "tol", positive=True)
    if "max_iter" in data:
        kw["max_iter"] = chk.integer(data, "max_iter", minimum=0)
    if "time_limit" in data:
        kw["time_limit"] = chk.number(data, "time_limit", positive=True)
    if "ipopt" in data:
        kw["ipopt"] = _ipopt_options(chk, data, "ipopt")
    return NlpSettings(**kw)


def _int_list(chk: _Checker, data, key) -> tuple:
    value = data[key]
    if not isinstance(value, list) or not value:
        raise chk.error(key, "must be a non-empty list of grid sizes (or auto)")
    sub = chk.sub(key)
    grids = tuple(sub.integer(value, i, minimum=2, maximum=100_000) for i in range(len(value)))
    if any(b <= a for a, b in zip(grids, grids[1:])):
        raise chk.error(key, "grid sizes must increase")
    return grids


def _ipopt_options(chk: _Checker, data, key) -> dict:
    opts = data[key]
    if opts is None:
        return {}
    if not isinstance(opts, dict):
        raise chk.error(key, "must be a mapping of Ipopt option names to values")
    for name, value in opts.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise chk.sub(key).error(name, "Ipopt options take a number or a string")
    return dict(opts)


def _stpp_settings(chk: _Checker, data) -> StppSettings:
    if data is None:
        data = {}
    chk.mapping(data, [f.name for f in dataclasses.fields(StppSettings)])
    kw = {}
    for key in ("switches", "starts", "max_iter", "seed", "warm_nodes", "jobs",
                "path_samples"):
        if key in data:
            minimum = {"switches": 1, "starts": 1, "max_iter": 0, "seed": 0,
                       "warm_nodes": 2, "jobs": 0, "path_samples": 1}[key]
            maximum = MAX_SWITCHES if key == "switches" else None
            kw[key] = chk.integer(data, key, minimum=minimum, maximum=maximum)
    if "ramp" in data:
        kw["ramp"] = chk.number(data, "ramp", nonnegative=True)
    for key in ("rtol", "atol", "tol", "search_rtol", "search_tol"):
        if key in data:
            kw[key] = chk.number(data, key, positive=True)
    return StppSettings(**kw)


_MISSION_KEYS = ("name", "description", "vehicle", "initial_state", "final_state",
                 "state_bounds", "objective", "final_time", "nlp",
                 "stpp")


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
    return _vehicle(_Checker(doc), doc.data, path.stem)


def builtin_vehicle(name: str) -> Vehicle:
    """The built-in vehicle ``name`` (see :data:`BUILTIN_VEHICLES`)."""
    doc = yamlio.Document(BUILTIN_VEHICLES[name], {}, f"builtin:{name}")
    return _vehicle(_Checker(doc), doc.data, name)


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
    chk = _Checker(doc)
    if doc.data is None:
        raise ConfigError("file is empty", file=doc.file)
    if isinstance(doc.data, dict) and "vehicle" not in doc.data and "mass" in doc.data:
        raise chk.error(None, "is a vehicle, not a mission (give the mission that names "
                              "it under 'vehicle')")
    data = chk.mapping(doc.data, _MISSION_KEYS, ("vehicle", "final_state"))
    name = chk.string(data, "name") if "name" in data else default_name
    if "description" in data:
        chk.string(data, "description")
    vehicle, vehicle_file = _mission_vehicle(chk, data["vehicle"], base)
    inputs = tuple(f for f in (None if doc.file.startswith(("builtin:", "<")) else doc.file,
                               vehicle_file) if f)
    initial_state = _state(chk, data, "initial_state")
    final_state = _state(chk, data, "final_state")
    return Mission(
        name=name,
        vehicle=vehicle,
        initial_state=initial_state,
        final_state=final_state,
        state_bounds=_state_bounds(chk, data, initial_state, final_state),
        objective=_objective(chk, data),
        nlp=_nlp_settings(chk.sub("nlp"), data.get("nlp")),
        stpp=_stpp_settings(chk.sub("stpp"), data.get("stpp")),
        source=doc.file,
        inputs=inputs,
    )


def _objective(chk: _Checker, data) -> Objective:
    """The mission keys ``objective`` (time | energy | {time: a, energy: b}) and
    ``final_time`` (T, or [lo, hi] with null for an open side)."""
    value = data.get("objective", "time")
    if value == "time":
        a, b = 1.0, 0.0
    elif value == "energy":
        a, b = 0.0, 1.0
    elif isinstance(value, dict):
        sub = chk.sub("objective")
        sub.mapping(value, ("time", "energy"), ("time", "energy"))
        a = sub.number(value, "time", nonnegative=True)
        b = sub.number(value, "energy", nonnegative=True)
        if a == 0 and b == 0:
            raise chk.error("objective", "the weights of time and energy are both 0")
    else:
        raise chk.error("objective", f"must be time, energy or {{time: a, energy: b}}, "
                                     f"not {_kind(value)}")
    lo, hi = -math.inf, math.inf
    if "final_time" in data:
        ft = data["final_time"]
        if isinstance(ft, list):
            if len(ft) != 2:
                raise chk.error("final_time", "must be a time in s or a list [lo, hi]")
            side = chk.sub("final_time")
            lo = side.number(ft, 0, positive=True) if ft[0] is not None else -math.inf
            hi = side.number(ft, 1, positive=True) if ft[1] is not None else math.inf
            if not lo < hi:
                raise chk.error("final_time", f"the lower end {lo:g} must be below the "
                                              f"upper end {hi:g}")
        else:
            lo = hi = chk.number(data, "final_time", positive=True)
    if a == 0 and not math.isfinite(hi):
        raise chk.error("objective", "energy alone needs a final time: give "
                                     "'final_time: T' or an upper bound [null, T]")
    return Objective(float(a), float(b), (lo, hi))


def _state_bounds(chk: _Checker, data, chi0, chiT) -> np.ndarray:
    """The mission key ``state_bounds: {name: [lo, hi]}`` (null: an open side) as
    (12, 2) limits, checked against the boundary states."""
    bounds = open_state_bounds()
    value = data.get("state_bounds")
    if value is None:
        return bounds
    sub = chk.sub("state_bounds")
    sub.mapping(value, STATE_NAMES)
    for i, name in enumerate(STATE_NAMES):
        if name not in value:
            continue
        pair = value[name]
        if not isinstance(pair, list) or len(pair) != 2:
            raise sub.error(name, f"must be a list [lo, hi] (null for an open side), "
                                  f"not {_kind(pair)}")
        side = sub.sub(name)
        for k in range(2):
            if pair[k] is not None:
                bounds[i, k] = side.number(pair, k)
        lo, hi = bounds[i]
        if not lo < hi:
            raise sub.error(name, f"the lower limit {lo:g} must be below the upper "
                                  f"limit {hi:g}")
        for key, state in (("initial_state", chi0), ("final_state", chiT)):
            if not lo <= state[i] <= hi:
                raise sub.error(name, f"the {key.replace('_', ' ')} has {name} = "
                                      f"{state[i]:g}, outside [{lo:g}, {hi:g}]")
    return bounds


def _mission_vehicle(chk: _Checker, value, base: Path | None) -> tuple:
    """(Vehicle, the vehicle file's path or None) of a mission's ``vehicle`` key."""
    if isinstance(value, dict):
        return _vehicle(chk.sub("vehicle"), value, "vehicle"), None
    if not isinstance(value, str) or not value.strip():
        raise chk.error("vehicle", "must be a file path, a built-in vehicle name "
                                   f"({', '.join(BUILTIN_VEHICLES)}) or a mapping")
    if value in BUILTIN_VEHICLES:
        return builtin_vehicle(value), None
    path = Path(value)
    if not path.is_absolute() and base is not None:
        path = base / path
    if not path.exists():
        raise chk.error("vehicle", f"vehicle file '{path}' does not exist (and "
                                   f"'{value}' is not a built-in vehicle)")
    return load_vehicle(path), str(path)


def with_overrides(settings, **changes):
    """Return ``settings`` with the non-``None`` entries of ``changes`` replaced.

    The command line uses this so that its options override the file's settings.
    """
    changes = {k: v for k, v in changes.items() if v is not None}
    return dataclasses.replace(settings, **changes) if changes else settings

