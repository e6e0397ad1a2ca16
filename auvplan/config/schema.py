"""The JSON Schemas of the vehicle and mission files and the configuration reference
page, both generated from the declarations in :mod:`auvplan.config.settings`.

The schemas are for editors (completion and checks while typing, through
``# yaml-language-server: $schema=...``) and other tools; ``auvplan schema
vehicle|mission`` prints them and ``configs/schema/`` holds the same text for the
shipped files (a test keeps it equal). ``auvplan schema reference`` prints
``docs/configuration.md`` (a test keeps that equal too). The validator at the boundary
(:mod:`auvplan.config.loader`) runs the same declarations and adds the rules that tie keys
together (positive definite inertia, thrust_min < thrust_max, a pitch off +-pi/2).
"""
from __future__ import annotations

import json

from auvplan.config import settings as s

DRAFT = "https://json-schema.org/draft/2020-12/schema"


def _tidy(node):
    """The generated schema without pydantic's per-key ``title`` (the key is its name)."""
    if isinstance(node, dict):
        return {k: _tidy(v) for k, v in node.items()
                if not (k == "title" and isinstance(v, str) and "properties" not in node)}
    if isinstance(node, list):
        return [_tidy(v) for v in node]
    return node


def vehicle_schema() -> dict:
    """The JSON Schema of a vehicle file."""
    out = _tidy(s.VehicleFile.model_json_schema())
    out.pop("title", None)
    return {"$schema": DRAFT, "$id": "auvplan-vehicle", "title": "auvplan vehicle", **out}


def mission_schema() -> dict:
    """The JSON Schema of a mission file (the vehicle by name, path or inline)."""
    out = _tidy(s.MissionFile.model_json_schema())
    out.pop("title", None)
    vehicle = _tidy(s.VehicleFile.model_json_schema())
    out["$defs"].update(vehicle.pop("$defs", {}))
    vehicle.pop("title", None)
    out["$defs"]["VehicleFile"] = vehicle
    prop = out["properties"]["vehicle"]
    prop["oneOf"] = [{"type": "string", "minLength": 1,
                      "description": "a built-in vehicle or a vehicle file"},
                     {"$ref": "#/$defs/VehicleFile"}]
    return {"$schema": DRAFT, "$id": "auvplan-mission", "title": "auvplan mission", **out}


SCHEMAS = {"vehicle": vehicle_schema, "mission": mission_schema}


def schema_text(kind: str) -> str:
    """The schema of ``kind`` (``vehicle`` or ``mission``) as JSON text."""
    return json.dumps(SCHEMAS[kind](), indent=2) + "\n"


# ------------------------------------------------------------------ reference page
def _resolve(prop: dict, defs: dict) -> dict:
    if "$ref" in prop:
        return defs[prop["$ref"].rsplit("/", 1)[1]]
    return prop


def _type(prop: dict, defs: dict) -> str:
    """A key's type in words, from its schema."""
    if "oneOf" in prop:
        return " or ".join(_type(p, defs) for p in prop["oneOf"])
    if "anyOf" in prop:
        return " or ".join(_type(p, defs) for p in prop["anyOf"] if p.get("type") != "null")
    if "$ref" in prop:
        return f"[{prop['$ref'].rsplit('/', 1)[1]}](#{_anchor(prop['$ref'])})"
    if "enum" in prop:
        return " \\| ".join(f"`{v}`" for v in prop["enum"])
    if "const" in prop:
        return f"`{prop['const']}`"
    kind = prop.get("type")
    if kind == "array":
        n = prop.get("minItems") if prop.get("minItems") == prop.get("maxItems") else None
        items = prop.get("items", {})
        inner = _type(items, defs) if items else "value"
        if "items" in items:  # a matrix
            return f"{n} x {items.get('minItems')} numbers" if n else f"list of ({inner})"
        return f"{n} x {inner}" if n else f"list of {inner}"
    if kind == "object":
        return "mapping"
    return {"number": "number", "integer": "integer", "string": "text",
            None: "any"}.get(kind, str(kind))


def _range(prop: dict) -> str:
    for key in ("anyOf", "oneOf"):
        if key in prop:
            return "; ".join(dict.fromkeys(filter(None, (_range(p) for p in prop[key]))))
    if prop.get("type") == "array":
        return _range(prop.get("items", {}))
    parts = []
    if "exclusiveMinimum" in prop:
        parts.append(f"> {prop['exclusiveMinimum']:g}")
    if "minimum" in prop:
        parts.append(f">= {prop['minimum']:g}")
    if "maximum" in prop:
        parts.append(f"<= {prop['maximum']:g}")
    return ", ".join(parts)


def _anchor(ref: str) -> str:
    return ref.rsplit("/", 1)[1].lower()


def _default(info) -> str:
    if info.is_required():
        return "required"
    value = info.default
    if value is None:
        return "not set"
    if isinstance(value, s.Section):
        return "defaults"
    if isinstance(value, tuple):
        value = list(value)
    return f"`{json.dumps(value)}`"


_ORDER = (("mission", "Mission file"), ("vehicle", "Vehicle file"),
          ("thruster", "A thruster (vehicle key `thrusters`)"),
          ("state", "A boundary state (`initial_state`, `final_state`)"),
          ("waypoint", "A waypoint (mission key `waypoints`)"),
          ("state_bounds", "State limits (`state_bounds`)"),
          ("current", "An ocean current (`current`)"),
          ("variables", "A current's variables (`current.variables`)"),
          ("origin", "The frame on the globe (`origin`)"),
          ("seabed", "The sea floor (`seabed`)"),
          ("keep_out", "A keep-out zone (`keep_out`)"),
          ("objective", "Objective weights (`objective`)"),
          ("tracking", "The tracking controller (mission key `tracking`)"),
          ("nlp", "The NLP (mission key `nlp`)"),
          ("stpp", "STPP_p (mission key `stpp`)"))


def reference_markdown() -> str:
    """The configuration reference (``docs/configuration.md``): every declared key with
    its type, range, default, unit and description.
    """
    lines = ["# Configuration reference", "",
             "<!-- generated by `auvplan schema reference` from auvplan/config/settings.py; "
             "a test keeps this file equal to it -->", "",
             "Every key of the vehicle and mission files, declared once in "
             "`auvplan/config/settings.py`. The validator, the JSON Schemas "
             "(`auvplan schema vehicle|mission`), the command-line ranges and this page "
             "come from that declaration. Units are SI, angles radians; a key not given "
             "takes its default. Rules that tie keys together (exactly one of "
             "`net_buoyancy` and `buoyancy`; `thrusters` or `thrust_min`/`thrust_max`; "
             "a positive definite inertia and mass matrix; `thrust_min` below "
             "`thrust_max`; state limits that contain the boundary states; a pitch off "
             "+-pi/2) are checked after the keys. A bad value is reported as one line, "
             "`FILE:LINE: key: problem`, with exit code 2.", ""]
    for name, title in _ORDER:
        model = s.SECTIONS[name]
        schema = model.model_json_schema()
        defs = schema.get("$defs", {})
        lines += [f"## {title}", f'<a id="{model.__name__.lower()}"></a>', "",
                  " ".join((model.__doc__ or "").split()), "",
                  "| key | type | range | default | unit | description |",
                  "|---|---|---|---|---|---|"]
        for key, info in model.model_fields.items():
            prop = schema["properties"][key]
            unit = prop.get("unit", "")
            desc = (info.description or "").replace("|", "\\|")
            lines.append(f"| `{key}` | {_type(prop, defs)} | {_range(prop)} | "
                         f"{_default(info)} | {unit} | {desc} |")
        lines.append("")
    return "\n".join(lines)
