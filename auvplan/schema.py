"""JSON Schemas of the vehicle and mission files, for editors (completion and checks
while typing, through ``# yaml-language-server: $schema=...``) and other tools.

The validator at the boundary (:mod:`auvplan.config`) stays the authority: it checks
what a schema cannot (positive definite inertia, thrust_min < thrust_max, a pitch off
+-pi/2, a reachable mission) and gives the one-line messages. The schemas take their
key lists from it (a test checks that they agree) and state types, shapes, units and
signs. ``auvplan schema vehicle|mission`` prints them; ``configs/schema/`` holds the
same text for the shipped files (a test keeps it equal).
"""
from __future__ import annotations

import json

from . import config as c

DRAFT = "https://json-schema.org/draft/2020-12/schema"


def _number(description, minimum=None, exclusive_minimum=None, maximum=None):
    out = {"type": "number", "description": description}
    if minimum is not None:
        out["minimum"] = minimum
    if exclusive_minimum is not None:
        out["exclusiveMinimum"] = exclusive_minimum
    if maximum is not None:
        out["maximum"] = maximum
    return out


def _vector(n, description, maximum=None):
    items = {"type": "number"}
    if maximum is not None:
        items["maximum"] = maximum
    return {"type": "array", "items": items, "minItems": n, "maxItems": n,
            "description": description}


def _integer(description, minimum=None, maximum=None):
    out = {"type": "integer", "description": description}
    if minimum is not None:
        out["minimum"] = minimum
    if maximum is not None:
        out["maximum"] = maximum
    return out


_VEHICLE_PROPERTIES = {
    "name": {"type": "string", "description": "Vehicle name"},
    "description": {"type": "string"},
    "mass": _number("m, kg", exclusive_minimum=0),
    "gravity": _number("g, m/s^2 (default 9.81)", exclusive_minimum=0),
    "net_buoyancy": _number("B - W, N (give this or buoyancy)"),
    "buoyancy": _number("B, N (give this or net_buoyancy)", minimum=0),
    "inertia": {"type": "array", "minItems": 3, "maxItems": 3,
                "items": _vector(3, "row"),
                "description": "I_0 about the body origin, kg m^2, 3 x 3 symmetric "
                               "positive definite"},
    "center_of_gravity": _vector(3, "r_G, m, body frame"),
    "center_of_buoyancy": _vector(3, "r_B, m, body frame"),
    "added_mass": _vector(6, "X_udot, Y_vdot, Z_wdot, K_pdot, M_qdot, N_rdot"),
    "damping_linear": _vector(6, "X_u, Y_v, Z_w, K_p, M_q, N_r (<= 0)", maximum=0),
    "damping_quadratic": _vector(6, "X_uu, Y_vv, Z_ww, K_pp, M_qq, N_rr (<= 0)",
                                 maximum=0),
    "thrust_min": _vector(6, "lower thrust bounds X, Y, Z (N), K, M, N (N m)"),
    "thrust_max": _vector(6, "upper thrust bounds X, Y, Z (N), K, M, N (N m), each "
                             "above thrust_min"),
    "power_coefficient": {"description": "k of the power model P = k |u|^1.5, W/N^1.5: "
                                         "one for all controls or one per control",
                          "oneOf": [{"type": "number", "minimum": 0},
                                    {"type": "array", "items": {"type": "number",
                                                                "minimum": 0}}]},
    "thrusters": {
        "type": "array", "minItems": 1,
        "description": "the actuators instead of thrust_min/thrust_max: tau = B u, the "
                       "controls u are the thrusters' forces",
        "items": {"type": "object", "additionalProperties": False,
                  "required": ["name", "min", "max"],
                  "properties": {
                      "name": {"type": "string", "minLength": 1},
                      "axis": {"enum": list(c.CONTROL_NAMES),
                               "description": "an idealised pure body force or moment"},
                      "position": _vector(3, "r, m, body frame"),
                      "direction": _vector(3, "d, body frame (normalised)"),
                      "min": _number("lower force bound, N (N m for K, M, N)"),
                      "max": _number("upper force bound, above min")},
                  "oneOf": [{"required": ["axis"]},
                            {"required": ["position", "direction"]}]}},
}

_STATE_DESCRIPTIONS = dict(zip(c.STATE_NAMES, (
    "m, earth frame (north)", "m (east)", "m (down)", "roll, rad", "pitch, rad (off +-pi/2)",
    "yaw, rad", "surge, m/s", "sway, m/s", "heave, m/s", "roll rate, rad/s",
    "pitch rate, rad/s", "yaw rate, rad/s")))

_NLP_PROPERTIES = {
    "nodes": _integer("a single grid of N intervals", 2, 100_000),
    "refine": {"description": "grid sizes solved in turn (increasing), or auto",
               "oneOf": [{"const": "auto"},
                         {"type": "array", "minItems": 1,
                          "items": {"type": "integer", "minimum": 2, "maximum": 100_000}}]},
    "solver": {"enum": list(c.SOLVERS), "description": "Ipopt backend"},
    "initial_times": {"type": "array", "items": {"type": "number", "exclusiveMinimum": 0},
                      "description": "final-time guesses of the cold starts, s"},
    "tol": _number("Ipopt's tol", exclusive_minimum=0),
    "max_iter": _integer("Ipopt's max_iter per level", 0),
    "time_limit": _number("wall-clock limit per Ipopt solve, s", exclusive_minimum=0),
    "ipopt": {"type": "object", "description": "further Ipopt options",
              "additionalProperties": {"type": ["number", "string"]}},
    "margin": _number("fraction of Heun's stability bound a grid may use",
                      exclusive_minimum=0, maximum=1),
    "accuracy": _number("automatic grids: relative error in T to reach",
                        exclusive_minimum=0),
    "flight_tolerance": _number("automatic grids: terminal error of the flown control",
                                exclusive_minimum=0),
    "max_nodes": _integer("automatic grids: the largest N", 2, 1_000_000),
    "start_max_iter": _integer("Ipopt iterations per cold start", 1),
    "jobs": _integer("processes for the cold starts (0: one per core)", 0),
    "smoothing": _number("weight of the control-variation term on warm levels, "
                         "relative to T (0: none)", minimum=0),
}

_STPP_PROPERTIES = {
    "switches": _integer("p, switching times (p + 1 arcs)", 1, c.MAX_SWITCHES),
    "starts": _integer("deterministic multi-starts", 1),
    "ramp": _number("junction ramp duration, s", minimum=0),
    "rtol": _number("DOP853 rtol", exclusive_minimum=0),
    "atol": _number("DOP853 atol", exclusive_minimum=0),
    "tol": _number("Ipopt's tol", exclusive_minimum=0),
    "search_rtol": _number("DOP853 rtol of the search phase (not above rtol: no search "
                           "phase)", exclusive_minimum=0),
    "search_tol": _number("Ipopt's tol and constr_viol_tol of the search phase",
                          exclusive_minimum=0),
    "max_iter": _integer("Ipopt's max_iter per start and phase", 0),
    "seed": _integer("seed of the perturbed starts", 0),
    "warm_nodes": _integer("grid of the internal NLP", 2),
    "jobs": _integer("processes for the starts (0: one per core)", 0),
    "path_samples": _integer("points per arc where the state limits are enforced", 1),
}


def vehicle_schema() -> dict:
    """The JSON Schema of a vehicle file."""
    return {
        "$schema": DRAFT, "$id": "auvplan-vehicle", "title": "auvplan vehicle",
        "description": "A 6-DOF AUV in Fossen's form (docs/model.md); SI units, radians.",
        "type": "object", "properties": dict(_VEHICLE_PROPERTIES),
        "required": list(c._VEHICLE_REQUIRED), "additionalProperties": False,
        "allOf": [{"oneOf": [{"required": ["net_buoyancy"]}, {"required": ["buoyancy"]}]},
                  {"oneOf": [{"required": ["thrust_min", "thrust_max"]},
                             {"required": ["thrusters"]}]}],
    }


def mission_schema() -> dict:
    """The JSON Schema of a mission file (the vehicle by name, path or inline)."""
    state = {"type": "object", "additionalProperties": False,
             "properties": {k: _number(v) for k, v in _STATE_DESCRIPTIONS.items()},
             "description": "components not given are 0"}
    vehicle = dict(vehicle_schema())
    for key in ("$schema", "$id", "title"):
        vehicle.pop(key)
    return {
        "$schema": DRAFT, "$id": "auvplan-mission", "title": "auvplan mission",
        "description": "A minimum-time transfer of a vehicle between two states.",
        "type": "object", "additionalProperties": False,
        "required": ["vehicle", "final_state"],
        "properties": {
            "name": {"type": "string"},
            "description": {"type": "string"},
            "vehicle": {"description": "a built-in vehicle ("
                                       + ", ".join(c.BUILTIN_VEHICLES) + "), a vehicle "
                                       "file (relative to this file) or the vehicle inline",
                        "oneOf": [{"type": "string", "minLength": 1}, vehicle]},
            "initial_state": state,
            "final_state": state,
            "objective": {"description": "what is minimised: time (default), energy, "
                                         "or weights {time: a, energy: b}",
                          "oneOf": [{"enum": ["time", "energy"]},
                                    {"type": "object", "additionalProperties": False,
                                     "required": ["time", "energy"],
                                     "properties": {"time": _number("weight of T", minimum=0),
                                                    "energy": _number("weight of E (J)",
                                                                      minimum=0)}}]},
            "final_time": {"description": "T fixed (s), or [lo, hi] with null open",
                           "oneOf": [{"type": "number", "exclusiveMinimum": 0},
                                     {"type": "array", "minItems": 2, "maxItems": 2,
                                      "items": {"type": ["number", "null"]}}]},
            "state_bounds": {
                "type": "object", "additionalProperties": False,
                "description": "limits of state components along the transfer: "
                               "[lo, hi], null for an open side",
                "properties": {k: {"type": "array", "minItems": 2, "maxItems": 2,
                                   "items": {"type": ["number", "null"]},
                                   "description": v}
                               for k, v in _STATE_DESCRIPTIONS.items()}},
            "nlp": {"type": "object", "additionalProperties": False,
                    "properties": dict(_NLP_PROPERTIES),
                    "not": {"required": ["nodes", "refine"]}},
            "stpp": {"type": "object", "additionalProperties": False,
                     "properties": dict(_STPP_PROPERTIES)},
        },
    }


SCHEMAS = {"vehicle": vehicle_schema, "mission": mission_schema}


def schema_text(kind: str) -> str:
    """The schema of ``kind`` (``vehicle`` or ``mission``) as JSON text."""
    return json.dumps(SCHEMAS[kind](), indent=2) + "\n"
