"""Every key of the vehicle, mission and solver sections, declared once.

Each key is a pydantic 2 field: its type, range, default, unit and one-line
description. Everything else is derived from these declarations:

* the validator at the boundary (:mod:`auvplan.config.loader` runs them and turns their
  errors into ``FILE:LINE: key: problem`` lines with :func:`problem_of`);
* the JSON Schemas of ``auvplan schema`` (:mod:`auvplan.config.schema`);
* the ranges the command line checks and shows (:func:`check_value`,
  :func:`range_text`);
* the reference page ``docs/configuration.md`` (:func:`auvplan.config.schema.reference_markdown`).

Rules that tie several keys together (a positive definite mass matrix, thrust_min
below thrust_max, limits that contain the boundary states) are not ranges of one key:
:mod:`auvplan.config.loader` checks them after these declarations have passed.

Units are SI and angles radians (docs/model.md).
"""
from __future__ import annotations

import difflib
import typing
from typing import Annotated, Any, Literal, Optional

from annotated_types import Len
from pydantic import (
    AllowInfNan,
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    StringConstraints,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic.fields import FieldInfo
from pydantic_core import PydanticCustomError

#: Names of the 12 state components, in the order of chi = (eta, nu).
STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
STATE_UNITS = ("m", "m", "m", "rad", "rad", "rad", "m/s", "m/s", "m/s", "rad/s", "rad/s",
               "rad/s")
_STATE_MEANING = ("north, earth frame", "east", "down", "roll", "pitch (off +-pi/2)", "yaw",
                  "surge", "sway", "heave", "roll rate", "pitch rate", "yaw rate")
#: Names of the 6 body forces and moments tau = (X, Y, Z, K, M, N).
CONTROL_NAMES = ("X", "Y", "Z", "K", "M", "N")
CONTROL_UNITS = ("N", "N", "N", "N m", "N m", "N m")
SOLVERS = ("casadi", "casadi-map", "ipopt")
#: Names of the NLP's default cold starts (docs/methods.md, "Cold starts").
COLD_STARTS = ("line", "tilt+++", "tilt+-+", "tilt++0")
#: The largest number of switching times of STPP_p (p + 1 arcs).
MAX_SWITCHES = 50
#: Default power coefficient of a thruster, W / N^1.5: ideal momentum theory,
#: P = |u|^1.5 / sqrt(2 rho A), for a 0.1 m propeller disc in sea water (rho = 1025).
DEFAULT_POWER_COEFFICIENT = 0.249

# ----------------------------------------------------------------------- value types
#: A finite number (an integer is accepted; a boolean or a string is not).
Real = Annotated[float, Strict(), AllowInfNan(False)]
Positive = Annotated[Real, Field(gt=0)]
NonNegative = Annotated[Real, Field(ge=0)]
NonPositive = Annotated[Real, Field(le=0)]
Whole = Annotated[int, Strict()]
Text = Annotated[str, Strict(), StringConstraints(min_length=1, pattern=r"\S")]
#: A grid size N (intervals of the NLP).
GridSize = Annotated[Whole, Field(ge=2, le=100_000)]
Vector3 = Annotated[tuple[Real, ...], Len(3, 3)]
Vector6 = Annotated[tuple[Real, ...], Len(6, 6)]


def setting(default=..., description: str = "", unit: str | None = None, schema=None,
            **constraints):
    """A declared key: ``Field`` with its one-line description and unit (the unit is
    kept in the JSON Schema as ``unit`` and on the reference page); ``schema`` edits
    the generated JSON Schema of a key that takes another form as well.
    """
    def extra(out: dict) -> None:
        if schema is not None:
            schema(out)
        if unit:
            out["unit"] = unit

    return Field(default, description=description, json_schema_extra=extra, **constraints)


def _custom(problem: str) -> PydanticCustomError:
    """An error whose text is the problem itself (see :func:`problem_of`)."""
    return PydanticCustomError("auvplan", problem)


class Section(BaseModel):
    """Base of every declared section: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    def to_dict(self) -> dict:
        """The keys that are set, as plain data the section reads back."""
        return _plain(self.model_dump(exclude_none=True))


def _plain(value):
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


# ---------------------------------------------------------------------------- vehicle
class Thruster(Section):
    """One actuator (vehicle key ``thrusters``; docs/model.md section 2): a propeller at
    ``position`` pushing along ``direction`` (body frame), whose force d u and moment
    (r x d) u enter tau; or, with ``axis``, an idealised pure body force or moment.
    """

    model_config = ConfigDict(json_schema_extra={"oneOf": [
        {"required": ["axis"]}, {"required": ["position", "direction"]}]})

    name: Text = setting(description="thruster name (unique in the vehicle)")
    axis: Optional[Literal[CONTROL_NAMES]] = setting(
        None, "an idealised pure body force or moment, instead of position and direction")
    position: Optional[Vector3] = setting(None, "r, body frame", "m")
    direction: Optional[Vector3] = setting(None, "d, body frame (normalised where used)")
    min: Real = setting(description="lower force bound (N m for an axis K, M or N)",
                        unit="N")
    max: Real = setting(description="upper force bound, above min", unit="N")
    time_constant: Optional[Positive] = setting(
        None, "T_c of its first-order lag u' = (c - u) / T_c (instead of the vehicle's "
              "time_constant)", "s")
    rate_limit: Optional[Positive] = setting(
        None, "the fastest change of its command (instead of the vehicle's rate_limit)",
        "N/s")

    @property
    def column(self):
        """Its column of the allocation B (tau = B u), shape (6,)."""
        import numpy as np

        if self.axis:
            return np.eye(6)[CONTROL_NAMES.index(self.axis)]
        d = np.asarray(self.direction, float)
        d = d / np.linalg.norm(d)
        return np.concatenate([d, np.cross(np.asarray(self.position, float), d)])


def _also_a_number(schema: dict) -> None:
    """JSON Schema of a list key that also takes one number for every entry."""
    items = dict(schema.get("items", {}))
    one = {k: schema.pop(k) for k in ("items", "type", "minItems", "maxItems")
           if k in schema}
    schema["oneOf"] = [items, one]


class VehicleFile(Section):
    """A vehicle file (or a mission's inline ``vehicle``): a 6-DOF AUV in Fossen's form
    (docs/model.md); SI units, radians.
    """

    model_config = ConfigDict(json_schema_extra={"allOf": [
        {"oneOf": [{"required": ["net_buoyancy"]}, {"required": ["buoyancy"]}]},
        {"oneOf": [{"required": ["thrust_min", "thrust_max"]}, {"required": ["thrusters"]}]},
    ]})

    name: Optional[Text] = setting(None, "vehicle name (default: the file's stem)")
    description: Optional[Text] = setting(None, "free text")
    mass: Positive = setting(description="m", unit="kg")
    gravity: Positive = setting(9.81, "g", "m/s^2")
    net_buoyancy: Optional[Real] = setting(None, "B - W (give this or buoyancy)", "N")
    buoyancy: Optional[NonNegative] = setting(None, "B (give this or net_buoyancy)", "N")
    inertia: Annotated[tuple[Vector3, ...], Len(3, 3)] = setting(
        description="I_0 about the body origin, 3 x 3 symmetric positive definite",
        unit="kg m^2")
    center_of_gravity: Vector3 = setting(description="r_G, body frame", unit="m")
    center_of_buoyancy: Vector3 = setting(description="r_B, body frame", unit="m")
    added_mass: Vector6 = setting(
        description="X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot (M_A = -diag)",
        unit="kg, kg m^2")
    damping_linear: Annotated[tuple[NonPositive, ...], Len(6, 6)] = setting(
        description="X_u, Y_v, Z_w, K_p, M_q, N_r (<= 0: dissipative)",
        unit="N s/m, N m s")
    damping_quadratic: Annotated[tuple[NonPositive, ...], Len(6, 6)] = setting(
        description="X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr (<= 0: dissipative)",
        unit="N s^2/m^2, N m s^2")
    thrust_min: Optional[Vector6] = setting(
        None, "lower bounds of X, Y, Z (N), K, M, N (N m); or give thrusters",
        "N, N m")
    thrust_max: Optional[Vector6] = setting(
        None, "upper bounds of X, Y, Z (N), K, M, N (N m), each above thrust_min",
        "N, N m")
    thrusters: Optional[Annotated[tuple[Thruster, ...], Len(1)]] = setting(
        None, "the actuators instead of thrust_min/thrust_max: tau = B u, the controls u "
              "are their forces")
    power_coefficient: Annotated[tuple[NonNegative, ...], Len(1)] = setting(
        (DEFAULT_POWER_COEFFICIENT,),
        "k_j of the power model P = sum k_j |u_j|^1.5: one for every control or one per "
        "control (docs/model.md section 4)", "W/N^1.5",
        schema=_also_a_number)

    time_constant: Optional[Annotated[tuple[Positive, ...], Len(1)]] = setting(
        None, "T_c of the thrusters' first-order lag u' = (c - u) / T_c, the command c "
              "what the methods plan (docs/model.md section 2b): one for every control or "
              "one per control (default: none, u = c)", "s", schema=_also_a_number)

    rate_limit: Optional[Annotated[tuple[Positive, ...], Len(1)]] = setting(
        None, "the fastest change of each command |c'| (docs/methods.md, \"Thruster rate "
              "limits\"): one for every control or one per control (default: none)",
        "N/s, N m/s", schema=_also_a_number)

    @field_validator("power_coefficient", "time_constant", "rate_limit", mode="before")
    @classmethod
    def _one_for_all(cls, value):
        return [value] if isinstance(value, (int, float)) and not isinstance(value, bool) \
            else value


# ---------------------------------------------------------------------------- mission
def _component(name: str, default):
    """The declaration of the state component ``name`` (its meaning and unit)."""
    i = STATE_NAMES.index(name)
    return setting(default, _STATE_MEANING[i], STATE_UNITS[i])


class State(Section):
    """A boundary state chi = (eta, nu); components not given are 0."""

    x: Real = _component("x", 0.0)
    y: Real = _component("y", 0.0)
    z: Real = _component("z", 0.0)
    phi: Real = _component("phi", 0.0)
    theta: Real = _component("theta", 0.0)
    psi: Real = _component("psi", 0.0)
    u: Real = _component("u", 0.0)
    v: Real = _component("v", 0.0)
    w: Real = _component("w", 0.0)
    p: Real = _component("p", 0.0)
    q: Real = _component("q", 0.0)
    r: Real = _component("r", 0.0)


class Waypoint(Section):
    """A point a mission passes between its initial and final states (mission key
    ``waypoints``, docs/missions.md, "Waypoints"): a partial state, the components not
    given free there; with ``within``, the position components given need only come
    within that distance of the given point.
    """

    x: Optional[Real] = _component("x", None)
    y: Optional[Real] = _component("y", None)
    z: Optional[Real] = _component("z", None)
    phi: Optional[Real] = _component("phi", None)
    theta: Optional[Real] = _component("theta", None)
    psi: Optional[Real] = _component("psi", None)
    u: Optional[Real] = _component("u", None)
    v: Optional[Real] = _component("v", None)
    w: Optional[Real] = _component("w", None)
    p: Optional[Real] = _component("p", None)
    q: Optional[Real] = _component("q", None)
    r: Optional[Real] = _component("r", None)
    within: Optional[Positive] = setting(
        None, "pass within this distance of the position given (over the position "
              "components given) instead of through it", "m")

    @model_validator(mode="after")
    def _something_given(self):
        given = [n for n in STATE_NAMES if getattr(self, n) is not None]
        if not given:
            raise _custom("gives no state component (give any of x, y, z, phi, theta, "
                          "psi, u, v, w, p, q, r)")
        if self.within is not None and not set(given) & {"x", "y", "z"}:
            raise _custom("within needs a position component (x, y or z) to measure the "
                          "distance from")
        return self


#: A state limit [lo, hi], None (null) for an open side.
Bound = Annotated[tuple[Optional[Real], ...], Len(2, 2)]


def _pair(value):
    if not isinstance(value, list) or len(value) != 2:
        raise _custom(f"must be a list [lo, hi] (null for an open side), not {kind(value)}")
    return value


class StateBounds(Section):
    """Limits of state components along the whole transfer: [lo, hi], null for an open
    side (mission key ``state_bounds``).
    """

    x: Optional[Bound] = _component("x", None)
    y: Optional[Bound] = _component("y", None)
    z: Optional[Bound] = _component("z", None)
    phi: Optional[Bound] = _component("phi", None)
    theta: Optional[Bound] = _component("theta", None)
    psi: Optional[Bound] = _component("psi", None)
    u: Optional[Bound] = _component("u", None)
    v: Optional[Bound] = _component("v", None)
    w: Optional[Bound] = _component("w", None)
    p: Optional[Bound] = _component("p", None)
    q: Optional[Bound] = _component("q", None)
    r: Optional[Bound] = _component("r", None)

    @field_validator(*STATE_NAMES, mode="before")
    @classmethod
    def _pairs(cls, value):
        return value if value is None else _pair(value)


class Variables(Section):
    """The velocity variables of a current's data set, where neither the CF standard
    names nor the common names (uo/vo/wo, water_u/water_v, u/v/w) apply.
    """

    east: Optional[Text] = setting(None, "the eastward velocity's variable")
    north: Optional[Text] = setting(None, "the northward velocity's variable")
    up: Optional[Text] = setting(None, "the upward velocity's variable (default: none, 0)")


class Current(Section):
    """An ocean current in the earth frame (mission key ``current``): constant
    (``x``, ``y``, ``z``; docs/model.md section 2a) or a gridded data set (``file``;
    section 2d) that varies in space. The vehicle's damping and added mass act on its
    velocity through the water; states are over ground.
    """

    x: Real = setting(0.0, "north component, earth frame", "m/s")
    y: Real = setting(0.0, "east component", "m/s")
    z: Real = setting(0.0, "down component", "m/s")
    file: Optional[Text] = setting(
        None, "a NetCDF or Zarr data set of the current (CF conventions; relative to "
              "the mission file), on longitude/latitude (with origin) or x/y in m, with "
              "optional depth and time axes")
    variables: Optional[Variables] = setting(None, "the data set's velocity variables")

    @model_validator(mode="after")
    def _one_kind(self):
        if self.file is not None and (self.x or self.y or self.z):
            raise _custom("give either the constant x, y, z or a file, not both")
        if self.variables is not None and self.file is None:
            raise _custom("variables needs a file")
        return self


class Origin(Section):
    """Where the mission's frame sits on the globe (mission key ``origin``): x north
    and y east of this point on the local tangent plane (docs/model.md section 2d).
    """

    lat: Annotated[Real, Field(ge=-89, le=89)] = setting(description="latitude",
                                                         unit="degree")
    lon: Annotated[Real, Field(ge=-180, le=360)] = setting(description="longitude",
                                                           unit="degree")


class Seabed(Section):
    """The sea floor (mission key ``seabed``): a bathymetry grid, GEBCO-style elevation
    (negative below sea level) or depth (positive down), that the vehicle keeps an
    altitude above along its whole path.
    """

    file: Text = setting(description="a NetCDF or Zarr data set (relative to the mission "
                                     "file), on longitude/latitude (with origin) or x/y")
    altitude: NonNegative = setting(1.0, "the least height above the bottom", "m")
    variable: Optional[Text] = setting(None, "the elevation or depth variable (default: "
                                             "elevation, depth, ...)")


class KeepOut(Section):
    """A zone the vehicle keeps out of (mission key ``keep_out``): a vertical cylinder,
    over a depth range or the whole water column (piles, moorings, a moored hull).
    """

    x: Real = setting(description="the axis's north position", unit="m")
    y: Real = setting(description="the axis's east position", unit="m")
    radius: Positive = setting(description="the cylinder's radius", unit="m")
    z: Optional[Bound] = setting(None, "[top, bottom] depths it spans (default: the "
                                       "whole water column)", "m")

    @field_validator("z", mode="before")
    @classmethod
    def _z_pair(cls, value):
        return value if value is None else _pair(value)


class Weights(Section):
    """Weights of J = a T + b E (mission key ``objective``)."""

    time: NonNegative = setting(description="a, the weight of T", unit="1/s")
    energy: NonNegative = setting(description="b, the weight of E", unit="1/J")


def _objective_schema(schema: dict) -> None:
    schema["oneOf"] = [{"enum": ["time", "energy"]}, {"$ref": schema.pop("$ref")}]


def _final_time_schema(schema: dict) -> None:
    pair = next(s for s in schema.pop("anyOf") if s.get("type") != "null")
    schema["oneOf"] = [pair["items"]["anyOf"][0], pair]


# ----------------------------------------------------------------------------- solvers
class NlpSettings(Section):
    """Settings of the discretised NLP (mission key ``nlp``; docs/methods.md)."""

    model_config = ConfigDict(json_schema_extra={"not": {"required": ["nodes", "refine"]}})

    nodes: Optional[GridSize] = setting(None, "a single grid of N intervals (instead of "
                                              "refine)")
    refine: Optional[Annotated[tuple[GridSize, ...], Len(1)]] = setting(
        None, "grid sizes N solved in turn, each warm-started from the last (increasing), "
              "or auto: chosen from the vehicle's fastest mode and refined until accuracy "
              "and flight_tolerance hold",
        schema=lambda out: out["anyOf"].append({"const": "auto"}))
    solver: Literal[SOLVERS] = setting("casadi-map", "Ipopt backend (docs/methods.md)")
    initial_times: tuple[Positive, ...] = setting(
        (), "final-time guesses of the cold starts on the first grid (empty: multiples of "
            "the vehicle's time scale)", "s")
    starts: tuple[Literal[COLD_STARTS], ...] = setting(
        (), "the default cold starts to solve on the first grid (empty: all four)")
    tol: Positive = setting(1e-8, "Ipopt's tol")
    max_iter: Annotated[Whole, Field(ge=0)] = setting(3000, "Ipopt's max_iter per grid "
                                                            "level")
    time_limit: Optional[Positive] = setting(None, "wall-clock limit per Ipopt solve", "s")
    ipopt: dict[str, Any] = setting({}, "further Ipopt options, passed through unchanged")
    margin: Optional[Annotated[Positive, Field(le=1)]] = setting(
        None, "fraction of Heun's stability bound h |lambda| <= 2 a grid may use "
              "(default 0.75)")
    accuracy: Positive = setting(1e-3, "automatic grids: the estimated relative error in T "
                                       "to reach")
    flight_tolerance: Positive = setting(
        8e-3, "automatic grids: the largest terminal error of the control flown with "
              "DOP853")
    max_nodes: Annotated[Whole, Field(ge=2, le=1_000_000)] = setting(
        16000, "automatic grids: the largest N")
    start_max_iter: Annotated[Whole, Field(ge=1)] = setting(
        300, "Ipopt iterations per cold start on the first grid")
    jobs: Annotated[Whole, Field(ge=0)] = setting(
        0, "processes for the cold starts (0: one per core); the result does not depend "
           "on it")
    smoothing: NonNegative = setting(
        1.5e-4, "weight of the thrust-effort term on warm-started levels, relative to "
                "the last level's T (0: the objective is T alone)")

    @field_validator("refine", mode="before")
    @classmethod
    def _auto(cls, value):
        if value == "auto":
            return None
        if isinstance(value, (list, tuple)) and any(
                isinstance(b, int) and isinstance(a, int) and b <= a
                for a, b in zip(value, value[1:])):
            raise _custom("grid sizes must increase")
        return value

    @field_validator("ipopt", mode="before")
    @classmethod
    def _options(cls, value):
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise _custom("must be a mapping of Ipopt option names to values")
        for name, v in value.items():
            if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                raise _custom(f"{name}: Ipopt options take a number or a string")
        return value

    @model_validator(mode="before")
    @classmethod
    def _one_grid_key(cls, data):
        if isinstance(data, dict) and data.get("nodes") is not None \
                and data.get("refine") is not None:
            raise _custom("give either 'nodes' or 'refine', not both")
        return data

    @model_validator(mode="wrap")
    @classmethod
    def _nodes_is_a_schedule(cls, data, handler):
        """``nodes: N`` is ``refine: [N]``: the section is checked as written (errors
        name ``nodes``), then built with the schedule in place of ``nodes``.
        """
        if isinstance(data, dict) and data.get("nodes") is not None:
            handler(data)
            data = {**data, "refine": [data["nodes"]], "nodes": None}
        return handler(data)


class StppSettings(Section):
    """Settings of the switching-time parameterisation STPP_p (mission key ``stpp``;
    docs/methods.md).
    """

    switches: Annotated[Whole, Field(ge=1, le=MAX_SWITCHES)] = setting(
        3, "p, the number of switching times (p + 1 arcs), of every leg")
    leg_switches: Optional[Annotated[tuple[Annotated[Whole, Field(ge=1, le=MAX_SWITCHES)],
                                           ...], Len(1)]] = setting(
        None, "p of each leg of a mission with waypoints (instead of switches for every "
              "leg)")
    starts: Annotated[Whole, Field(ge=1)] = setting(
        4, "deterministic multi-starts (continuing the plan of p - 1: the NLP's structure, "
           "its bang-bang variant and that plan split at its starts - 1 best-ranked arcs)")
    ramp: NonNegative = setting(0.0, "duration of the linear thrust ramps at the "
                                     "junctions (0: jumps)", "s")
    hessian: Literal["limited-memory", "exact"] = setting(
        "limited-memory", "Ipopt's Hessian of the Lagrangian in a start's search: its "
                          "limited-memory approximation (the polish then takes Newton's "
                          "steps with the exact one where it applies), or exact throughout "
                          "(a second-order adjoint over the arcs; minimum time without "
                          "ramps): fewer iterations, other optima, several times slower")
    rtol: Positive = setting(1e-11, "DOP853 rtol of every arc")
    atol: Positive = setting(1e-12, "DOP853 atol of every arc")
    tol: Positive = setting(1e-9, "Ipopt's tol")
    search_rtol: Positive = setting(
        1e-8, "DOP853 rtol of a start's search phase, polished at rtol (not above rtol: "
              "one phase)")
    search_tol: Positive = setting(1e-6, "Ipopt's tol and constr_viol_tol of the search "
                                         "phase")
    max_iter: Annotated[Whole, Field(ge=0)] = setting(
        100, "Ipopt's max_iter per start and phase; a limited-memory start at it, or "
             "stalled before it, goes on with the exact Hessian for as many more "
             "(minimum time, constant arcs)")
    seed: Annotated[Whole, Field(ge=0)] = setting(0, "seed of the perturbed starts")
    warm_nodes: Optional[Annotated[Whole, Field(ge=2)]] = setting(
        None, "grid of the internal NLP when no NLP result is given (default: its first "
              "stable grid)")
    jobs: Annotated[Whole, Field(ge=0)] = setting(
        0, "processes for the starts (0: one per core); the result does not depend on it")
    path_samples: Annotated[Whole, Field(ge=1)] = setting(
        16, "points inside every arc where the state limits are enforced")


class TrackingSettings(Section):
    """Weights of the tracking controller (mission key ``tracking``; docs/methods.md,
    "Tracking"): Bryson's rule, Q_ii = 1 / delta_i^2 for the deviation delta_i one
    would accept in state i, R_jj = 1 / (thrust * range_j)^2.
    """

    position: Positive = setting(0.05, "accepted position deviation", "m")
    attitude: Positive = setting(0.05, "accepted attitude deviation", "rad")
    velocity: Positive = setting(0.05, "accepted velocity deviation", "m/s")
    rate: Positive = setting(0.05, "accepted angular-rate deviation", "rad/s")
    thrust: Positive = setting(1.0, "accepted feedback thrust, as a fraction of each "
                                    "control's range (bound to bound)")
    terminal: Positive = setting(10.0, "terminal weight Q_f = terminal Q")
    points: Annotated[Whole, Field(ge=10, le=1_000_000)] = setting(
        2000, "grid of the Riccati solution and of the stored gains")


class MissionFile(Section):
    """A mission file: a transfer of a vehicle between two states."""

    name: Optional[Text] = setting(None, "mission name, used for default output names "
                                         "(default: the file's stem)")
    description: Optional[Text] = setting(None, "free text")
    vehicle: Any = setting(description="a built-in vehicle, a vehicle file (relative to "
                                       "this file) or the vehicle inline")
    initial_state: State = setting(State(), "chi_0 (components not given are 0)")
    final_state: State = setting(description="chi_T (components not given are 0)")
    waypoints: Optional[tuple[Waypoint, ...]] = setting(
        None, "partial states passed in order between initial_state and final_state, "
              "one leg of the plan each (docs/missions.md, \"Waypoints\")")
    state_bounds: Optional[StateBounds] = setting(None, "limits along the transfer")
    current: Current = setting(Current(), "the water's velocity over ground (default: "
                                          "still water)")
    origin: Optional[Origin] = setting(None, "the frame's origin on the globe, for data "
                                             "sets on longitude/latitude")
    start_time: Optional[Text] = setting(None, "the plan's t = 0 in a data set's time "
                                               "(ISO 8601, UTC)")
    seabed: Optional[Seabed] = setting(None, "a bathymetry grid to keep clear of")
    keep_out: Optional[tuple[KeepOut, ...]] = setting(
        None, "vertical cylinders the vehicle keeps out of")
    initial_thrust: Optional[tuple[Real, ...]] = setting(
        None, "the thrust at t = 0 of a vehicle with a thruster lag or rate limit, one "
              "per control (default: zeros)", "N, N m")
    objective: Weights = setting(
        Weights(time=1.0, energy=0.0),
        "what is minimised: time (default), energy, or weights {time: a, energy: b}",
        schema=_objective_schema)
    final_time: Optional[Annotated[tuple[Optional[Positive], ...], Len(2, 2)]] = setting(
        None, "T fixed, or [lo, hi] with null for an open side", "s",
        schema=_final_time_schema)
    thrust_reserve: Annotated[Real, Field(ge=0, lt=1)] = setting(
        0.0, "fraction of each thrust range kept back for the feedback: both methods plan "
             "within bounds moved in by reserve * range / 2 at each end")
    tracking: TrackingSettings = setting(TrackingSettings(), "the tracking controller")
    nlp: NlpSettings = setting(NlpSettings(), "the discretised NLP")
    stpp: StppSettings = setting(StppSettings(), "the switching-time parameterisation")

    @field_validator("vehicle", mode="before")
    @classmethod
    def _vehicle(cls, value):
        if isinstance(value, dict) or (isinstance(value, str) and value.strip()):
            return value
        raise _custom("must be a file path, a built-in vehicle name or a mapping")

    @field_validator("initial_state", "nlp", "stpp", "state_bounds", "current", "tracking",
                     mode="before")
    @classmethod
    def _empty_is_default(cls, value):
        return {} if value is None else value

    @field_validator("objective", mode="before")
    @classmethod
    def _objective(cls, value):
        if value == "time":
            return {"time": 1.0, "energy": 0.0}
        if value == "energy":
            return {"time": 0.0, "energy": 1.0}
        if not isinstance(value, dict):
            raise _custom(f"must be time, energy or {{time: a, energy: b}}, not "
                          f"{kind(value)}")
        return value

    @field_validator("final_time", mode="before")
    @classmethod
    def _fixed(cls, value):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return [value, value]
        if isinstance(value, list) and len(value) != 2 or not isinstance(value, list):
            raise _custom("must be a time in s or a list [lo, hi]")
        return value


#: The declared sections, by the name the command line and the docs use.
SECTIONS = {"vehicle": VehicleFile, "thruster": Thruster, "mission": MissionFile,
            "state": State, "waypoint": Waypoint, "state_bounds": StateBounds, "current": Current,
            "variables": Variables, "origin": Origin, "seabed": Seabed, "keep_out": KeepOut,
            "objective": Weights,
            "nlp": NlpSettings, "stpp": StppSettings, "tracking": TrackingSettings}


# ------------------------------------------------------------------- error messages
def kind(value) -> str:
    """What a value is, for messages: ``a list``, ``a string ('x')``, ..."""
    if value is None:
        return "empty"
    if isinstance(value, bool):
        return f"a boolean ({value})"
    if isinstance(value, str):
        return f"a string ({value!r})" if len(value) < 30 else "a string"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return "a list"
    return f"{type(value).__name__} ({value!r})"


def _strip(tp):
    """The type under Optional[...] and Annotated[...], with its constraints."""
    metadata = []
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp, *extra = typing.get_args(tp)
            for m in extra:  # a Field(...) inside Annotated holds its constraints
                metadata.extend(m.metadata if isinstance(m, FieldInfo) else [m])
        elif origin is typing.Union:
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) != 1:
                return tp, metadata
            tp = args[0]
        else:
            return tp, metadata


def _at(model, loc):
    """(type, constraints) of the value at ``loc`` inside ``model``; None past what is
    declared (a free mapping).
    """
    tp, metadata = model, []
    for part in loc:
        if isinstance(tp, type) and issubclass(tp, BaseModel) and part in tp.model_fields:
            info = tp.model_fields[part]
            tp, metadata = _strip(info.annotation)
            metadata += info.metadata
        elif typing.get_origin(tp) in (tuple, list) and isinstance(part, int):
            tp, metadata = _strip(typing.get_args(tp)[0])
        else:
            return None, []
    return tp, metadata


def _length(metadata):
    for m in metadata:
        if isinstance(m, Len):
            return m.min_length, m.max_length
    return None, None


def problem_of(model, error: dict) -> tuple:
    """``(key path, problem)`` of one pydantic error of validating ``model``: the path
    of the key the problem is about (empty: the document itself) and the problem in the
    project's words ("must be positive, not -1").
    """
    loc, kind_, ctx, value = tuple(error["loc"]), error["type"], error.get("ctx") or {}, \
        error.get("input")
    if kind_ == "auvplan":
        return loc, error["msg"]
    if kind_ == "missing":
        return loc[:-1], f"missing required key '{loc[-1]}'"
    if kind_ == "extra_forbidden":
        parent, _ = _at(model, loc[:-1])
        allowed = list(parent.model_fields) if isinstance(parent, type) else []
        close = []
        if "_" in str(loc[-1]):  # the same first word first: state_limits
            head = str(loc[-1]).split("_")[0] + "_"
            close = difflib.get_close_matches(
                str(loc[-1]), [a for a in allowed if a.startswith(head)], n=1, cutoff=0.0)
        close = close or difflib.get_close_matches(str(loc[-1]), allowed, n=1, cutoff=0.75)
        return loc, "unknown key" + (f" (did you mean '{close[0]}'?)" if close else "")
    if kind_ in ("float_type", "float_parsing"):
        return loc, f"must be a number, not {kind(value)}"
    if kind_ in ("int_type", "int_parsing", "int_from_float"):
        return loc, f"must be a whole number, not {kind(value)}"
    if kind_ in ("string_type", "string_too_short", "string_pattern_mismatch"):
        return loc, f"must be a non-empty string, not {kind(value)}"
    if kind_ == "finite_number":
        return loc, f"must be finite, not {value}"
    if kind_ == "greater_than":
        gt = ctx["gt"]
        return loc, (f"must be positive, not {value:g}" if gt == 0
                     else f"must be above {gt:g}, not {value:g}")
    if kind_ == "greater_than_equal":
        ge = ctx["ge"]
        if isinstance(value, float) or ge == 0 and not isinstance(value, int):
            return loc, (f"must not be negative, not {value:g}" if ge == 0
                         else f"must be at least {ge:g}, not {value:g}")
        return loc, f"must be at least {ge}, not {value}"
    if kind_ == "less_than_equal":
        le = ctx["le"]
        if le == 0:
            return loc, f"must not be positive, not {value:g}"
        return loc, f"must be at most {le:g}, not {value:g}"
    if kind_ == "literal_error":
        choices = ctx["expected"].replace("'", "").replace(" or ", ", ")
        return loc, f"must be one of {choices}, not {value!r}"
    if kind_ in ("too_short", "too_long"):
        lo, hi = _length(_at(model, loc)[1])
        actual = ctx.get("actual_length")
        if lo is not None and lo == hi:
            return loc, f"must have {lo} entries, not {actual}"
        if kind_ == "too_short":
            return loc, f"must have at least {ctx.get('min_length')} entries, not {actual}"
        return loc, f"must have at most {ctx.get('max_length')} entries, not {actual}"
    if kind_ in ("tuple_type", "list_type"):
        return loc, f"must be a list, not {kind(value)}"
    if kind_ in ("model_type", "model_attributes_type", "dict_type"):
        return loc, f"must be a mapping, not {kind(value)}"
    return loc, error["msg"][:1].lower() + error["msg"][1:]


def _priority(error: dict) -> int:
    """Errors reported first: an unknown key (a misspelling explains a missing key),
    then the rest in the order of the declaration.
    """
    return 0 if error["type"] == "extra_forbidden" else 1


def first_problem(model, exc: ValidationError) -> tuple:
    """The ``(key path, problem)`` reported for a failed validation (one line)."""
    errors = sorted(exc.errors(include_url=False), key=_priority)
    return problem_of(model, errors[0])


# ---------------------------------------------------------------- the command line
def field_range(section: str, key: str) -> tuple:
    """``(lowest, highest, lowest excluded)`` the declaration allows for a key (None:
    open), e.g. ``field_range("nlp", "nodes") == (2, 100000, False)``.
    """
    _, metadata = _at(SECTIONS[section], (key,))
    lo = hi = None
    above = False
    for m in metadata:
        if getattr(m, "ge", None) is not None:
            lo, above = m.ge, False
        if getattr(m, "gt", None) is not None:
            lo, above = m.gt, True
        if getattr(m, "le", None) is not None:
            hi = m.le
    return lo, hi, above


def check_value(section: str, key: str, value):
    """Check ``value`` against the declaration of ``section.key`` (its type, range and
    rules), as the file's key is checked; raises ``ValueError`` with the problem.
    """
    model = SECTIONS[section]
    try:
        model.model_validate({key: value})
    except ValidationError as exc:
        raise ValueError(first_problem(model, exc)[1]) from None
    return value


def range_text(section: str, key: str) -> str:
    """The declared range of a key for help texts: ``2 to 100000``, ``at least 1``, or
    the choices.
    """
    tp, _ = _at(SECTIONS[section], (key,))
    if typing.get_origin(tp) is tuple and typing.get_origin(typing.get_args(tp)[0]) is Literal:
        return "any of " + ", ".join(map(str, typing.get_args(typing.get_args(tp)[0])))
    if typing.get_origin(tp) is Literal:
        return ", ".join(map(str, typing.get_args(tp)))
    lo, hi, above = field_range(section, key)
    if lo is not None and hi is not None:
        return f"{'above ' if above else ''}{lo:g} to {hi:g}"
    if lo is not None:
        return f"{'above' if above else 'at least'} {lo:g}"
    return "" if hi is None else f"at most {hi:g}"
