"""HDF5 result files: the one writer and reader of both methods' results.

The layout (every group, dataset and attribute, with units) is written once, in
docs/format.md. Reading a file gives the result object the solver returned, its
:class:`~auvplan.config.loader.Mission` parsed once from ``/config/mission``. Files are
written to a temporary file in the target directory and renamed over the target when
complete (:func:`atomic_h5`), so an interrupted write never leaves a partial file under
the final name.
"""
from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import os
import sys
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from auvplan import __version__
from auvplan.config import yamlio
from auvplan.config.errors import ResultFileError
from auvplan.config.loader import (
    CONTROL_NAMES,
    CONTROL_UNITS,
    STATE_NAMES,
    STATE_UNITS,
    load_mission_text,
)
from auvplan.methods.result import NlpResult, StartOutcome, StppResult, StppStartOutcome
from auvplan.model.structure import KINDS
from auvplan.numerics import interrupt

#: HDF5 column types of record fields, by their annotation.
_H5_TYPES = {"str": "S80", "float": "f8", "int": "i8", "bool": "?"}
_CASTS = {"str": lambda v: v.decode() if isinstance(v, bytes) else str(v), "float": float,
          "int": int, "bool": bool}


def _write_records(fh, name, records, cls):
    """A list of ``cls`` dataclass records as one compound dataset, a column per field."""
    dt = np.dtype([(f.name, _H5_TYPES[f.type]) for f in dataclasses.fields(cls)])
    return fh.create_dataset(name, data=np.array(
        [tuple(getattr(r, f) for f in dt.names) for r in records], dtype=dt))


def _read_records(ds, cls) -> list:
    """The records written by :func:`_write_records` (fields the file lacks keep their
    defaults).
    """
    types = {f.name: f.type for f in dataclasses.fields(cls)}
    return [cls(**{k: _CASTS[types[k]](row[k]) for k in ds.dtype.names if k in types})
            for row in ds[()]]

_STAGES = ("build", "nl_write", "import", "setup", "ipopt", "load", "total")


def _remove_stale_temporaries(path: Path):
    """Delete temporaries of ``path`` left by writers that were killed (SIGKILL)."""
    for tmp in path.parent.glob(f".{path.name}.tmp-*"):
        try:
            pid = int(tmp.name.rsplit("-", 1)[1])
            os.kill(pid, 0)  # still running: its file, leave it
        except ProcessLookupError:
            tmp.unlink(missing_ok=True)
        except (ValueError, PermissionError, OSError):
            continue


@contextmanager
def atomic_path(path):
    """A temporary path beside ``path``, renamed over it when the block ends without an
    error: readers see the old file or the complete new one, never a partial write.

    The one atomic write of the package (HDF5 results through :func:`atomic_h5`, the
    CSV summaries through :func:`write_csv`). SIGINT and SIGTERM that arrived during
    the block are raised before the rename (:func:`auvplan.numerics.interrupt.check`); a
    temporary left by a killed writer is removed by the next write of that path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        interrupt.check()
        yield tmp
        # a signal that arrived inside C code or a destructor may have been swallowed
        # there: ask before the file takes its final name
        interrupt.check()
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@contextmanager
def atomic_h5(path, update: bool = False):
    """Open ``path`` for writing through a temporary file renamed over it on success
    (:func:`atomic_path`).

    With ``update``, the temporary starts as a copy of the existing file (to add or
    replace groups); the file keeps its old content until the new one is complete.
    Every writer of result files goes through here.
    """
    import shutil

    with atomic_path(path) as tmp:
        if update:
            shutil.copyfile(path, tmp)
        with h5py.File(tmp, "r+" if update else "w") as fh:
            yield fh


def _sha256(path) -> str:
    import hashlib

    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "unreadable"


#: The distributions that install each module whose version a result records.
_DISTRIBUTIONS = {"numpy": ("numpy",), "scipy": ("scipy",), "pyomo": ("pyomo",),
                  "casadi": ("casadi",), "cyipopt": ("cyipopt", "cyipopt-wheels")}


def _installed_version(dists) -> str:
    """The version of the first of ``dists`` that is installed, read from its metadata
    without importing it (an STPP command from an NLP file does not import Pyomo), or
    "unavailable": an optional piece missing is no reason to lose a result.
    """
    from importlib import metadata

    for dist in dists:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return "unavailable"


def _ipopt_version() -> str:
    """The version of the Ipopt that solves: the C library's own (``GetIpoptVersion``),
    or cyipopt's where Ipopt is called through it; "unavailable" if neither loads.
    """
    from auvplan.solvers import ipopt_c

    try:
        found = ipopt_c.version()
        if found is None:
            import cyipopt

            found = cyipopt.IPOPT_VERSION
        return ".".join(map(str, found))
    except Exception:
        return "unavailable"


def provenance(result) -> dict:
    """Versions, command line, time, host and input hashes, as root attributes."""
    import platform
    import socket

    versions = {"auvplan_version": __version__, "python_version": platform.python_version(),
                "hdf5_version": h5py.version.hdf5_version, "h5py_version": h5py.__version__}
    for mod, dists in _DISTRIBUTIONS.items():
        versions[f"{mod}_version"] = _installed_version(dists)
    versions["ipopt_version"] = _ipopt_version()
    versions.update({
        "command": " ".join(sys.argv),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "host": socket.gethostname(),
        "inputs": [str(p) for p in result.inputs],
        "inputs_sha256": [_sha256(p) for p in result.inputs],
    })
    return versions


def _common_attrs(fh, result, method, extra=None):
    fh.attrs["method"] = method
    fh.attrs["status"] = result.status
    fh.attrs["converged"] = bool(result.converged)
    fh.attrs["final_time"] = float(result.final_time) if result.converged else np.nan
    fh.attrs["final_time_units"] = "s"
    fh.attrs["mission"] = result.mission_name
    fh.attrs["state_violation"] = float(result.state_violation)
    fh.attrs["energy"] = float(result.energy)
    fh.attrs["energy_units"] = "J"
    for key, value in provenance(result).items():
        fh.attrs[key] = value
    for key, value in (extra or {}).items():
        fh.attrs[key] = value
    fh.create_dataset("config/mission", data=result.mission.to_yaml())
    fh.attrs["current"] = np.asarray(result.mission.current, float)
    fh.attrs["current_units"] = "m/s, earth frame (x north, y east, z down)"
    for key, value in ocean_attrs(result.mission).items():
        fh.attrs[key] = value


_PROBLEM: list = []   # (mission, its Problem): the last one written, for its pieces


def _problem_of(mission):
    """The mission's Problem, built once for all the pieces of one file written (its
    splines are fitted to the data sets).
    """
    from auvplan.model.problem import Problem

    if not _PROBLEM or _PROBLEM[0][0] is not mission:
        _PROBLEM[:] = [(mission, Problem.from_mission(mission))]
    return _PROBLEM[0][1]


def ocean_attrs(mission) -> dict:
    """The data sets a plan was made on (docs/format.md): per gridded current and
    seabed its file, SHA-256, variables and the window the plan used (its spline's
    extent, x/y/z in m, t in s after start_time), and the resampling notes.
    """
    if mission.current_field is None and mission.seabed is None:
        return {}
    problem = _problem_of(mission)
    out = {}
    for name, grid, spline in (
            ("current", mission.current_field, problem.model.field),
            ("seabed", None if mission.seabed is None else mission.seabed.grid,
             problem.seabed)):
        if grid is None or spline is None:
            continue
        out[f"{name}_file"] = str(grid.file)
        out[f"{name}_sha256"] = grid.sha256
        out[f"{name}_variables"] = list(grid.variables)
        out[f"{name}_window"] = "; ".join(f"{a} [{lo:g}, {hi:g}]"
                                          for a, (lo, hi) in spline.extent().items())
        out[f"{name}_notes"] = list(spline.notes)
    if mission.start_time:
        out["start_time"] = mission.start_time
    if mission.seabed is not None:
        out["seabed_altitude"] = float(mission.seabed.altitude)
    return out


def _control_labels(result, width: int) -> tuple:
    """(names, units) of the controls of a result: its vehicle's
    (:attr:`~auvplan.config.loader.Vehicle.control_names`), X ... N for six controls without a
    mission, and u0, u1, ... otherwise.
    """
    vehicle = result.mission.vehicle if result.mission is not None else None
    if vehicle is not None and len(vehicle.control_names) == width:
        return vehicle.control_names, vehicle.control_units
    if width == len(CONTROL_NAMES):
        return CONTROL_NAMES, CONTROL_UNITS
    return tuple(f"u{j}" for j in range(width)), ("",) * width


def _json(options: dict) -> str:
    """Solver options as JSON text (numpy scalars as numbers)."""
    return json.dumps(options, sort_keys=True,
                      default=lambda v: v.item() if hasattr(v, "item") else str(v))


def _options(ds) -> dict:
    """Solver options stored as JSON text (files of auvplan 0.1 before it: YAML, read
    through the one YAML reader).
    """
    text = _text(ds)
    try:
        return json.loads(text) or {}
    except json.JSONDecodeError:
        return yamlio.parse(text, ds.name).data or {}


def _stored_mission(fh, path):
    """The mission a result file stores (``/config/mission``), parsed once."""
    try:
        return load_mission_text(_text(fh["config/mission"]), f"{path}:/config/mission")
    except KeyError:
        raise ResultFileError(f"{path}: holds no mission (/config/mission)") from None


def _trajectory(fh, result):
    name = "trajectory" if result.converged else "last_iterate"
    g = fh.require_group(name)
    if not result.converged:
        g.attrs["warning"] = f"not a solution: the solver stopped with status {result.status}"
        g.attrs["final_time"] = float(result.final_time)
    t = g.create_dataset("time", data=result.time)
    t.attrs["units"] = "s"
    t.make_scale("time")
    # the component axes as labelled dimension scales: xarray (h5netcdf) then opens
    # the group with named dimensions and coordinates
    labels = {}
    control_names, control_units = _control_labels(result, np.shape(result.control)[1])
    for axis, names, units in (("state_component", STATE_NAMES, STATE_UNITS),
                               ("velocity_component", STATE_NAMES[6:], STATE_UNITS[6:]),
                               ("thrust_component", control_names, control_units)):
        d = g.create_dataset(axis, data=np.array(names, dtype=h5py.string_dtype()))
        d.attrs["units_of_each"] = list(units)
        d.make_scale(axis)
        labels[axis] = d
    full = np.asarray(result.state, float)
    s = g.create_dataset("state", data=full[:, :12])
    s.attrs["units"] = list(STATE_UNITS)
    s.attrs["names"] = list(STATE_NAMES)
    s.dims[0].attach_scale(t)
    s.dims[1].attach_scale(labels["state_component"])
    # nu_r = nu - (R^T v_c, 0): the velocity through the water (docs/model.md s. 2a)
    r = g.create_dataset("relative_velocity", data=_relative_velocity(result))
    r.attrs["units"] = list(STATE_UNITS[6:])
    r.attrs["description"] = "velocity through the water, body frame (state: over ground)"
    r.dims[0].attach_scale(t)
    r.dims[1].attach_scale(labels["velocity_component"])
    n_lag = (len(control_names) if result.mission is not None
             and result.mission.vehicle.lagged else 0)
    if full.shape[1] > 12 + n_lag:  # the plan's clock, a state in a current that varies
        k = g.create_dataset("clock", data=full[:, 12 + n_lag])   # in time (s. 2d)
        k.attrs["units"] = "s"
        k.attrs["description"] = ("the plan's clock t, a state where the current varies "
                                  "in time (equal to time)")
        k.dims[0].attach_scale(t)
    if n_lag:  # a thruster lag: the actual thrust is a state (s. 2b)
        a = g.create_dataset("actual_thrust", data=full[:, 12:12 + n_lag])
        a.attrs["units"] = list(control_units)
        a.attrs["names"] = list(control_names)
        a.attrs["description"] = ("the thrust the lagged thrusters give, u' = (c - u) / "
                                  "T_c; control holds the command c")
        a.dims[0].attach_scale(t)
        a.dims[1].attach_scale(labels["thrust_component"])
    c = g.create_dataset("control", data=result.control)
    c.attrs["units"] = list(control_units)
    c.attrs["names"] = list(control_names)
    c.dims[1].attach_scale(labels["thrust_component"])
    if c.shape[0] == t.shape[0]:
        c.attrs["piecewise"] = "sampled at time"
        c.dims[0].attach_scale(t)
    else:  # NLP: one value per interval
        c.attrs["piecewise"] = "constant on [time[k], time[k+1])"
        ct = g.create_dataset("control_time", data=result.time[:-1])
        ct.attrs["units"] = "s"
        ct.attrs["description"] = "start of each control interval"
        ct.make_scale("control_time")
        c.dims[0].attach_scale(ct)


def _state(traj) -> np.ndarray:
    """The stored states, (K, 12), with a thruster lag (K, 12 + n_u): the actual
    thrusts after them, as the methods return them.
    """
    parts = [traj["state"][()]]
    if "actual_thrust" in traj:
        parts.append(traj["actual_thrust"][()])
    if "clock" in traj:
        parts.append(traj["clock"][()][:, None])
    return np.hstack(parts) if len(parts) > 1 else parts[0]


def _relative_velocity(result) -> np.ndarray:
    """nu_r of the stored states, (K, 6), in the mission's current."""
    state = np.asarray(result.state, float)
    mission = result.mission
    if mission is None or (not np.any(mission.current) and mission.current_field is None):
        return state[:, 6:12]
    return _problem_of(mission).model.relative_velocity(
        state, np.asarray(result.time, float))


def write_csv(path, rows, columns) -> Path:
    """A table of dict rows as CSV, one column per name in ``columns`` (a key a row
    does not have is an empty cell), written atomically (:func:`atomic_path`).
    """
    import csv

    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, restval="", extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    return Path(path)


def write_nlp(path, result, attrs=None) -> Path:
    """Write an :class:`~auvplan.methods.result.NlpResult` to ``path`` (atomically)."""
    with atomic_h5(path) as fh:
        _common_attrs(fh, result, "nlp", attrs)
        fh.attrs["solver"] = result.solver
        if result.diagnosis:
            fh.attrs["diagnosis"] = result.diagnosis
        fh.attrs["nodes"] = result.nodes
        fh.attrs["wall_time"] = result.wall_time
        _write_legs(fh, result)
        _trajectory(fh, result)
        fh.attrs["start"] = result.start
        fh.attrs["stiffness"] = float(result.stiffness)
        fh.attrs["stiffness_units"] = "1/s"
        fh.attrs["warnings"] = list(result.warnings) or [""]
        dt = np.dtype([("nodes", "i8"), ("status", "S16"), ("ipopt_status", "S40"),
                       ("iterations", "i8"), ("iterations_total", "i8"),
                       ("final_time", "f8"), ("constraint_violation", "f8"),
                       ("warm_start", "?"), ("winner", "S24"), ("step_ratio", "f8"),
                       ("time_error", "f8"), ("flight_error", "f8"),
                       ("smoothing", "f8"), ("smoothing_cost", "f8")]
                      + [(f"time_{s}", "f8") for s in _STAGES])
        rows = np.array([(lv.nodes, lv.status, lv.ipopt_status, lv.iterations,
                          lv.iterations_total, lv.final_time, lv.constraint_violation,
                          lv.warm_start, lv.winner, lv.step_ratio, lv.time_error,
                          lv.flight_error, lv.smoothing, lv.smoothing_cost)
                         + tuple(lv.times.get(s, 0.0) for s in _STAGES)
                         for lv in result.levels], dtype=dt)
        levels = fh.create_dataset("nlp/levels", data=rows)
        levels.attrs["time_units"] = "s"
        levels.attrs["step_ratio"] = "h |lambda_max| / 2 for the solved T (stable: <= 1)"
        _write_records(fh, "nlp/starts", [s for lv in result.levels for s in lv.starts],
                       StartOutcome)
        lam = fh.create_dataset("nlp/costate", data=result.costate)
        lam.attrs["description"] = ("multipliers of the Heun defects, Ipopt's convention "
                                    "L = f + lambda^T g: estimates of the costate")
        fh.create_dataset("nlp/ipopt_options",
                          data=_json(result.options))
        sdt = np.dtype([("kind", "i1"), ("start", "f8"), ("end", "f8"), ("mean", "f8")])
        for name, arcs in result.structure.items():
            d = fh.create_dataset(f"structure/{name}", data=np.array(
                [(KINDS[a["kind"]], a["start"], a["end"], a["mean"]) for a in arcs],
                dtype=sdt))
            d.attrs["kind"] = "-1 lower bound, 0 interior or singular, +1 upper bound"
            d.attrs["units"] = "s"
    return Path(path)


def write_stpp(path, result, attrs=None) -> Path:
    """Write a :class:`~auvplan.methods.result.StppResult` to ``path`` (atomically).

    Layout: root attributes as for the NLP plus ``switches``, ``terminal_error`` (max
    abs, re-integration), ``nlp_final_time``; ``/arcs/duration`` (p+1, s),
    ``/arcs/thrust`` (p+1, 6), ``/arcs/ramp`` (scalar, s); the re-integrated dense
    trajectory under ``/trajectory``; ``/stpp/initial_guess/{duration,thrust}`` (the
    start that won), ``/stpp/starts`` (every start's outcome). An unconverged result
    keeps arcs and trajectory under ``/last_iterate`` instead.
    """
    with atomic_h5(path) as fh:
        _common_attrs(fh, result, "stpp", attrs)
        fh.attrs["switches"] = (int(result.switches) if np.ndim(result.switches) == 0
                                else [int(q) for q in result.switches])
        _write_legs(fh, result)
        fh.attrs["terminal_error"] = float(result.terminal_error)
        fh.attrs["nlp_final_time"] = float(result.nlp_final_time)
        fh.attrs["wall_time"] = result.wall_time
        fh.attrs["starts_converged"] = int(result.starts_converged)
        if result.diagnosis:
            fh.attrs["diagnosis"] = result.diagnosis
        base = "" if result.converged else "last_iterate/"
        d = fh.create_dataset(f"{base}arcs/duration", data=result.durations)
        d.attrs["units"] = "s"
        t = fh.create_dataset(f"{base}arcs/thrust", data=result.thrusts)
        names, units = _control_labels(result, np.shape(result.thrusts)[1])
        t.attrs["units"] = list(units)
        t.attrs["names"] = list(names)
        r = fh.create_dataset(f"{base}arcs/ramp", data=float(result.ramp))
        r.attrs["units"] = "s"
        if result.ramps is not None:  # rate-limited thrusters: each ramp its own length
            r = fh.create_dataset(f"{base}arcs/ramps", data=np.asarray(result.ramps, float))
            r.attrs["units"] = "s"
            r.attrs["description"] = ("from the initial thrust to the first arc's, then "
                                      "each junction's: the change over the rate limit")
        _trajectory(fh, result)
        if not result.converged:
            fh["last_iterate"].attrs["final_time"] = float(result.final_time)
        g = fh.create_group("stpp/initial_guess")
        g.attrs["start"] = result.initial_guess.get("name", "")
        g.create_dataset("duration", data=np.asarray(result.initial_guess["durations"]))
        g.create_dataset("thrust", data=np.asarray(result.initial_guess["thrusts"]))
        _write_records(fh, "stpp/starts", result.starts, StppStartOutcome)
        fh.create_dataset("stpp/options", data=_json(result.options))
        if result.terminal_multipliers is not None:
            m = fh.create_dataset("stpp/terminal_multipliers",
                                  data=np.asarray(result.terminal_multipliers, float))
            m.attrs["description"] = ("Ipopt's multipliers y of x(t_f) = chi_T (L = t_f + "
                                      "y^T x(t_f)); the costate at t_f is -y")
    return Path(path)


def _write_legs(fh, result):
    """``/legs``: one row per leg (start, duration, miss, nodes, switches; docs/format.md)."""
    from auvplan.methods.result import Leg

    if not result.legs:
        return
    d = _write_records(fh, "legs", result.legs, Leg)
    d.attrs["units"] = "start, duration: s; miss: the state's units (m for positions)"
    d.attrs["description"] = ("one row per leg, in order; miss: how far the re-flown plan "
                              "misses the leg's waypoint (the final state for the last)")


def _read_legs(fh) -> list:
    from auvplan.methods.result import Leg

    return _read_records(fh["legs"], Leg) if "legs" in fh else []


def _switches(value):
    """``switches`` as stored: one p, or p per leg."""
    value = np.asarray(value)
    return int(value) if value.ndim == 0 else tuple(int(v) for v in value)


def _text(ds) -> str:
    value = ds[()]
    return value.decode() if isinstance(value, bytes) else str(value)


def read_nlp(path):
    """Read an NLP result file back into an :class:`~auvplan.methods.result.NlpResult`.

    Raises
    ------
    ResultFileError
        If the file is missing, not HDF5 or not an auvplan NLP result.
    """
    from auvplan.methods.result import LevelStats, NlpResult, StartOutcome

    path = Path(path)
    with _open(path) as fh:
        if fh.attrs.get("method") != "nlp":
            raise ResultFileError(f"{path}: not an auvplan NLP result "
                                  f"(method {fh.attrs.get('method')!r})")
        status = str(fh.attrs["status"])
        traj = fh["trajectory"] if "trajectory" in fh else fh["last_iterate"]
        T = float(fh.attrs["final_time"]) if "trajectory" in fh else float(
            traj.attrs["final_time"])
        levels = [LevelStats(nodes=int(r["nodes"]), status=r["status"].decode(),
                             ipopt_status=r["ipopt_status"].decode(),
                             iterations=int(r["iterations"]),
                             final_time=float(r["final_time"]),
                             constraint_violation=float(r["constraint_violation"]),
                             times={s: float(r[f"time_{s}"]) for s in _STAGES},
                             iterations_total=int(r["iterations_total"]),
                             warm_start=bool(r["warm_start"]),
                             winner=r["winner"].decode(), step_ratio=float(r["step_ratio"]),
                             time_error=float(r["time_error"]),
                             flight_error=float(r["flight_error"]),
                             **{k: float(r[k]) for k in ("smoothing", "smoothing_cost")
                                if k in r.dtype.names})
                  for r in fh["nlp/levels"][()]]
        if levels and "nlp/starts" in fh:
            levels[0].starts = _read_records(fh["nlp/starts"], StartOutcome)
        structure = {}
        names = {v: k for k, v in KINDS.items()}
        for name in fh.get("structure", {}):
            structure[name] = [{"kind": names[int(r["kind"])], "start": float(r["start"]),
                                "end": float(r["end"]), "mean": float(r["mean"])}
                               for r in fh["structure"][name][()]]
        return NlpResult(
            status=status, final_time=T, time=traj["time"][()], state=_state(traj),
            control=traj["control"][()], costate=fh["nlp/costate"][()], levels=levels,
            solver=str(fh.attrs.get("solver", "")),
            mission=_stored_mission(fh, path),
            wall_time=float(fh.attrs.get("wall_time", 0.0)), structure=structure,
            state_violation=float(fh.attrs.get("state_violation", 0.0)),
            energy=float(fh.attrs.get("energy", float("nan"))),
            options=_options(fh["nlp/ipopt_options"]),
            inputs=tuple(fh.attrs.get("inputs", ())),
            diagnosis=str(fh.attrs.get("diagnosis", "")),
            warnings=[str(w) for w in fh.attrs.get("warnings", ()) if str(w)],
            start=str(fh.attrs.get("start", "")),
            stiffness=float(fh.attrs.get("stiffness", np.nan)), legs=_read_legs(fh))


def _open(path):

    path = Path(path)
    try:
        return h5py.File(path, "r")
    except FileNotFoundError:
        raise ResultFileError(f"{path}: file does not exist") from None
    except OSError:
        raise ResultFileError(f"{path}: not an HDF5 file (or a damaged one)") from None


def read_stpp(path):
    """Read an STPP result file back into an :class:`~auvplan.methods.result.StppResult`."""
    from auvplan.methods.result import StppResult

    with _open(path) as fh:
        if fh.attrs.get("method") != "stpp":
            raise ResultFileError(f"{path}: not an auvplan STPP result")
        conv = "trajectory" in fh
        base = fh if conv else fh["last_iterate"]
        traj = fh["trajectory"] if conv else fh["last_iterate"]
        T = float(fh.attrs["final_time"]) if conv else float(traj.attrs["final_time"])
        starts = _read_records(fh["stpp/starts"], StppStartOutcome)
        guess = fh["stpp/initial_guess"]
        return StppResult(
            status=str(fh.attrs["status"]), final_time=T,
            switches=_switches(fh.attrs["switches"]), durations=base["arcs/duration"][()],
            legs=_read_legs(fh),
            thrusts=base["arcs/thrust"][()], ramp=float(base["arcs/ramp"][()]),
            ramps=base["arcs/ramps"][()] if "arcs/ramps" in base else None,
            terminal_error=float(fh.attrs["terminal_error"]), time=traj["time"][()],
            state=_state(traj), control=traj["control"][()], starts=starts,
            initial_guess={"name": str(guess.attrs.get("start", "")),
                           "durations": guess["duration"][()],
                           "thrusts": guess["thrust"][()]},
            nlp_final_time=float(fh.attrs.get("nlp_final_time", np.nan)),
            diagnosis=str(fh.attrs.get("diagnosis", "")),
            mission=_stored_mission(fh, path),
            wall_time=float(fh.attrs.get("wall_time", 0.0)),
            state_violation=float(fh.attrs.get("state_violation", 0.0)),
            energy=float(fh.attrs.get("energy", float("nan"))),
            options=_options(fh["stpp/options"]),
            inputs=tuple(fh.attrs.get("inputs", ())),
            terminal_multipliers=(fh["stpp/terminal_multipliers"][()]
                                  if "stpp/terminal_multipliers" in fh else None))


def read_result(path):
    """Read any auvplan result file: an NlpResult or an StppResult."""
    with _open(path) as fh:
        method = fh.attrs.get("method")
    reader = _READERS.get(str(method))
    if reader is None:
        raise ResultFileError(f"{path}: not an auvplan result file (no 'method' attribute)")
    return reader(path)


def write_result(path, result, attrs=None) -> Path:
    """Write an NLP or STPP result (atomically); ``attrs`` go on the root as well."""
    return _WRITERS[type(result)](path, result, attrs)


#: The reader of each method's files, by the file's ``method`` attribute.
_READERS = {"nlp": read_nlp, "stpp": read_stpp}
#: The writer of each kind of result.
_WRITERS = {NlpResult: write_nlp, StppResult: write_stpp}


def read_attrs(path) -> dict:
    """The root attributes of a result file (provenance and summary)."""
    with _open(path) as fh:
        return {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in fh.attrs.items()}


# ------------------------------------------------------------------- tracking, export
def write_tracking(path, tracker) -> Path:
    """Add a plan's feedback (:class:`auvplan.analysis.tracking.Tracker`) to its result file as
    ``/tracking`` (the file is rewritten through a temporary copy, docs/format.md).
    """
    with atomic_h5(path, update=True) as fh:
        if "tracking" in fh:
            del fh["tracking"]
        g = fh.create_group("tracking")
        t = g.create_dataset("time", data=tracker.time)
        t.attrs["units"] = "s"
        k = g.create_dataset("gains", data=tracker.gains)
        k.attrs["description"] = ("K(t), shape (M, n_u, n_x): u = sat(u_ref + K (x_ref - "
                                  "x)) within the vehicle's thrust bounds")
        g.create_dataset("state", data=tracker.state).attrs["description"] = "x_ref(t)"
        g.create_dataset("control", data=tracker.control).attrs["description"] = "u_ref(t)"
        g.create_dataset("slope", data=tracker.slope).attrs["description"] = (
            "x_ref' at both ends of each interval (cubic Hermite interpolation)")
        g.attrs["lower"], g.attrs["upper"] = tracker.lower, tracker.upper
    return Path(path)


def read_tracking(path):
    """The ``/tracking`` of a result file as a :class:`~auvplan.analysis.tracking.Tracker`, or
    None when the plan was not tracked (``auvplan track``).
    """
    from auvplan.analysis.tracking import Tracker

    with _open(path) as fh:
        if "tracking" not in fh:
            return None
        g = fh["tracking"]
        return Tracker(g["time"][()], g["gains"][()], g["state"][()], g["control"][()],
                       np.asarray(g.attrs["lower"], float), np.asarray(g.attrs["upper"], float),
                       g["slope"][()])


def write_pmp(path, report) -> None:
    """Add ``/pmp`` (a :class:`~auvplan.analysis.pmp.PmpReport`) to a result file
    (:func:`auvplan.outputs.hdf5.atomic_h5`: a temporary copy
    renamed over it when complete).
    """
    with atomic_h5(path, update=True) as fh:
        if "pmp" in fh:
            del fh["pmp"]
        g = fh.create_group("pmp")
        g.create_dataset("time", data=report.time).attrs["units"] = "s"
        g.create_dataset("costate", data=report.costate)
        g.create_dataset("switching_function", data=report.switching)
        g.create_dataset("hamiltonian", data=report.hamiltonian)
        g.attrs["hamiltonian_mean"] = report.hamiltonian_mean
        g.attrs["hamiltonian_spread"] = report.hamiltonian_spread
        for name, value in report.consistency.items():
            g.attrs[f"consistency_{name}"] = value
            g.attrs[f"decisive_{name}"] = report.decisive[name]
            arcs = np.array(report.singular_arcs[name], float).reshape(-1, 2)
            g.create_dataset(f"singular_arcs/{name}", data=arcs).attrs["units"] = "s"
