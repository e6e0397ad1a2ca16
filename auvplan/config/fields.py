"""Gridded data sets (ocean currents, bathymetry) read into the mission's frame.

A data set is opened with xarray (NetCDF through h5netcdf or SciPy, or a Zarr store)
and read into a :class:`GridData` record in the mission's own axes and units
(docs/model.md section 2d):

* horizontal positions in metres, x north and y east of the mission's ``origin``
  (:func:`local_plane`: a local tangent plane for longitude/latitude grids), or the
  data set's own ``x``/``y`` in metres;
* depth in metres, positive down (a CF ``positive: up`` axis is turned round);
* time in seconds after the mission's ``start_time``;
* velocities north, east, down (:func:`enu_to_ned`, the one conversion from the
  east/north/up components of CF data sets).

Everything here is data: the spline that the physics evaluates is built from a
:class:`GridData` by :mod:`auvplan.model.field`. Every problem with a file is a
:class:`FieldError` with one line naming the file and what is wrong; the loader adds
the mission file, line and key.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: CF standard names of the velocity components, and the common variable names.
STANDARD_NAMES = {"east": "eastward_sea_water_velocity",
                  "north": "northward_sea_water_velocity",
                  "up": "upward_sea_water_velocity"}
COMMON_NAMES = {"east": ("uo", "water_u", "u"), "north": ("vo", "water_v", "v"),
                "up": ("wo", "water_w", "w")}
#: Names of a bathymetry variable: GEBCO's elevation (negative below sea level) or a
#: depth (positive down).
ELEVATION_NAMES = ("elevation", "height", "altitude", "z", "topo", "bathymetry")
DEPTH_NAMES = ("depth", "h", "bathy", "sea_floor_depth_below_sea_surface")
#: WGS 84.
EARTH_A = 6378137.0
EARTH_F = 1.0 / 298.257223563


class FieldError(ValueError):
    """A data set that cannot be used: the message names the file and the problem."""


@dataclass(frozen=True)
class Origin:
    """The mission's local frame on the globe: x north, y east of (lat, lon), degrees."""

    lat: float
    lon: float


@dataclass(frozen=True)
class GridData:
    """A gridded field in the mission's frame.

    Attributes
    ----------
    axes : tuple of str
        The axes of ``values`` after the component axis, a subsequence of
        ("t", "z", "x", "y"); an axis not listed is one the field is constant along.
    coords : tuple of ndarray
        Each axis's coordinates, strictly increasing: x, y, z in m, t in s after the
        mission's start.
    values : ndarray, shape (n_components, *sizes)
        For a current, (3, ...) velocities north, east, down in m/s; for a seabed,
        (1, ...) the depth of the bottom in m, positive down.
    components : tuple of bool
        Which of the three velocity components the data set gives (the rest are 0).
    file : str
        The data set's path.
    sha256 : str
        The checksum of its bytes (of every file of a Zarr store), for provenance.
    variables : tuple of str
        The variables read.
    """

    axes: tuple
    coords: tuple
    values: np.ndarray
    components: tuple
    file: str
    sha256: str
    variables: tuple

    def extent(self) -> dict:
        """{axis: (lo, hi)} of the data."""
        return {a: (float(c[0]), float(c[-1])) for a, c in zip(self.axes, self.coords)}

    def describe(self) -> str:
        """The file and its extent, one line (``show``)."""
        units = {"x": "m", "y": "m", "z": "m", "t": "s"}
        parts = [f"{a} [{lo:g}, {hi:g}] {units[a]}" for a, (lo, hi) in self.extent().items()]
        return f"{self.file} ({', '.join(parts) or 'one value'})"


def enu_to_ned(east, north, up):
    """(north, east, down) from east/north/up components: the frame change of
    docs/model.md section 2d, written once. Missing components are None (zero).
    """
    zero = 0.0 if east is None and north is None else np.zeros_like(
        east if east is not None else north)
    return (zero if north is None else north, zero if east is None else east,
            zero if up is None else -np.asarray(up))


def local_plane(lat, lon, origin: Origin):
    """x north and y east of ``origin`` in m for latitudes and longitudes in degrees.

    The local tangent plane of WGS 84 at the origin: x = M (lat - lat_0),
    y = N cos(lat_0) (lon - lon_0), with M and N the meridional and prime-vertical radii
    of curvature at lat_0 (docs/model.md section 2d gives its error: about 8 m at 10 km
    from the origin at 45 degrees, from the curvature of the parallels).
    """
    phi0 = math.radians(origin.lat)
    e2 = EARTH_F * (2.0 - EARTH_F)
    w = math.sqrt(1.0 - e2 * math.sin(phi0) ** 2)
    M = EARTH_A * (1.0 - e2) / w ** 3
    N = EARTH_A / w
    x = M * np.radians(np.asarray(lat, float) - origin.lat)
    dlon = (np.asarray(lon, float) - origin.lon + 180.0) % 360.0 - 180.0
    y = N * math.cos(phi0) * np.radians(dlon)
    return x, y


def checksum(path: Path) -> str:
    """SHA-256 of a file, or of a directory's files in sorted order (a Zarr store)."""
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for f in files:
        if path.is_dir():
            h.update(str(f.relative_to(path)).encode())
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def open_dataset(path: Path):
    """The data set at ``path`` (NetCDF or Zarr), or :class:`FieldError`."""
    try:
        import xarray as xr
    except ImportError:  # pragma: no cover - a dependency
        raise FieldError("reading a gridded field needs xarray (pip install xarray "
                         "h5netcdf)") from None
    if not path.exists():
        raise FieldError(f"'{path}' does not exist")
    try:
        if path.is_dir() or path.suffix == ".zarr":
            return xr.open_zarr(path, consolidated=None)
        return xr.open_dataset(path)
    except ImportError as exc:
        raise FieldError(f"'{path}' needs a reader that is not installed ({exc})") from None
    except Exception:
        raise FieldError(f"'{path}' is not a NetCDF or Zarr data set") from None


_AXIS_NAMES = {"lon": ("longitude", "lon", "nav_lon", "x_lon"),
               "lat": ("latitude", "lat", "nav_lat"),
               "x": ("x", "north", "x_north"), "y": ("y", "east", "y_east"),
               "z": ("depth", "z", "deptht", "lev", "level", "elevation_axis"),
               "t": ("time", "t", "ocean_time", "time_counter")}


def _axis_of(ds, dim: str) -> str | None:
    """Which axis a dimension is: lon, lat, x, y, z, t, or None."""
    var = ds[dim] if dim in ds.variables else None
    attrs = {} if var is None else {k: str(v).lower() for k, v in var.attrs.items()}
    std, units, axis = attrs.get("standard_name", ""), attrs.get("units", ""), \
        attrs.get("axis", "")
    if std == "longitude" or units in ("degrees_east", "degree_east", "degrees_e"):
        return "lon"
    if std == "latitude" or units in ("degrees_north", "degree_north", "degrees_n"):
        return "lat"
    if std in ("depth", "height", "altitude") or attrs.get("positive") in ("up", "down"):
        return "z"
    if std == "time" or axis == "t" or (var is not None and var.dtype.kind == "M"):
        return "t"
    name = dim.lower()
    for kind, names in _AXIS_NAMES.items():
        if name in names:
            return kind
    return {"x": "x", "y": "y", "z": "z"}.get(axis)


def _find(ds, role: str, given: str | None, path: Path) -> str | None:
    if given is not None:
        if given not in ds.data_vars:
            raise FieldError(f"'{path}' has no variable '{given}' (it has "
                             f"{_listing(ds)})")
        return given
    for name, var in ds.data_vars.items():
        if str(var.attrs.get("standard_name", "")) == STANDARD_NAMES[role]:
            return str(name)
    for name in COMMON_NAMES[role]:
        if name in ds.data_vars:
            return name
    return None


def _listing(ds) -> str:
    names = sorted(map(str, ds.data_vars))
    return ", ".join(names) if names else "no variables"


@dataclass(frozen=True)
class _Frame:
    """Where the data set's axes sit in the mission: the origin, t = 0."""

    origin: Origin | None
    start_time: np.datetime64 | None


def _coordinates(ds, var, path: Path, frame: _Frame):
    """The variable's axes in the mission's frame: (axes, coords, array, flips)."""
    arr = var
    for dim in list(var.dims):
        if var.sizes[dim] == 1 and _axis_of(ds, dim) is None:
            arr = arr.isel({dim: 0})
    kinds = {}
    for dim in arr.dims:
        kind = _axis_of(ds, dim)
        if kind is None:
            raise FieldError(f"'{path}': dimension '{dim}' of '{var.name}' is not "
                             "longitude, latitude, x, y, depth or time")
        if kind in kinds.values():
            raise FieldError(f"'{path}': two dimensions of '{var.name}' are {kind}")
        kinds[dim] = kind
    if {"lon", "lat"} & set(kinds.values()) and {"x", "y"} & set(kinds.values()):
        raise FieldError(f"'{path}': mixes longitude/latitude with x/y")
    coords = {}
    for dim, kind in kinds.items():
        c = ds[dim].values if dim in ds.variables else np.arange(arr.sizes[dim], float)
        if kind == "t":
            c = _seconds(c, ds[dim] if dim in ds.variables else None, path, frame)
        else:
            c = np.asarray(c, float)
        if kind == "z":
            attrs = ds[dim].attrs if dim in ds.variables else {}
            if str(attrs.get("positive", "down")).lower() == "up":
                c = -c
        if kind in ("lon", "lat"):
            if frame.origin is None:
                raise FieldError(f"'{path}' is on longitude/latitude: give the mission "
                                 "key origin: {lat: .., lon: ..}")
        coords[dim] = c
    if frame.origin is not None:
        for dim, kind in list(kinds.items()):
            if kind in ("lon", "lat"):
                lat0 = np.full(1, frame.origin.lat)
                lon0 = np.full(1, frame.origin.lon)
                x, y = (local_plane(coords[dim], lon0, frame.origin) if kind == "lat"
                        else local_plane(lat0, coords[dim], frame.origin))
                coords[dim] = x if kind == "lat" else y
                kinds[dim] = "x" if kind == "lat" else "y"
    return kinds, coords, arr


def _seconds(values, var, path: Path, frame: _Frame) -> np.ndarray:
    """A time axis in s after the mission's start_time."""
    values = np.asarray(values)
    if values.dtype.kind != "M":
        units = "" if var is None else str(var.attrs.get("units", ""))
        raise FieldError(f"'{path}': the time axis has no CF time units ('{units}'), e.g. "
                         "'seconds since 2026-01-01T00:00:00'")
    if frame.start_time is None:
        raise FieldError(f"'{path}' has a time axis: give the mission key start_time "
                         "(ISO 8601) that places t = 0 of the plan in it")
    t = (values - frame.start_time) / np.timedelta64(1, "ns") * 1e-9
    if not t.min() <= 0.0 <= t.max():
        lo, hi, at = (str(np.datetime64(v, "s")) for v in
                      (values.min(), values.max(), frame.start_time))
        raise FieldError(f"start_time {at} is outside the time axis of '{path}' "
                         f"[{lo}, {hi}]")
    return t.astype(float)


def _ordered(kinds: dict, coords: dict, arr, path: Path, name: str):
    """The array in axis order ("t", "z", "x", "y"), each axis increasing."""
    order = [d for k in ("t", "z", "x", "y") for d, kk in kinds.items() if kk == k]
    data = np.asarray(arr.transpose(*order).values, float)
    axes, cs = [], []
    for i, dim in enumerate(order):
        c = coords[dim]
        d = np.diff(c)
        if len(c) > 1 and np.all(d < 0):
            c = c[::-1]
            data = np.flip(data, axis=i)
        elif len(c) > 1 and not np.all(d > 0):
            raise FieldError(f"'{path}': the coordinate '{dim}' of '{name}' is not "
                             "monotonic")
        if len(c) == 1:  # constant along an axis of one value
            data = np.take(data, 0, axis=len(axes))
            continue
        axes.append(kinds[dim])
        cs.append(c)
    return tuple(axes), tuple(cs), data


def read_current(path, variables: dict | None = None, origin: Origin | None = None,
                 start_time: np.datetime64 | None = None) -> GridData:
    """A current's data set as north/east/down velocities on the mission's axes.

    Parameters
    ----------
    path : str or Path
    variables : dict, optional
        {"east": name, "north": name, "up": name} where neither the CF standard names
        nor the common names (uo/vo/wo, water_u/water_v, u/v/w) apply.
    origin : Origin, optional
        The mission's frame, needed for a longitude/latitude grid.
    start_time : numpy.datetime64, optional
        The plan's t = 0, needed for a data set with a time axis.

    Raises
    ------
    FieldError
    """
    path = Path(path)
    ds = open_dataset(path)
    variables = variables or {}
    names = {role: _find(ds, role, variables.get(role), path) for role in STANDARD_NAMES}
    if names["east"] is None or names["north"] is None:
        raise FieldError(f"'{path}' has no eastward and northward velocity (by CF "
                         "standard_name, uo/vo, water_u/water_v or u/v; name them "
                         f"with current.variables); it has {_listing(ds)}")
    frame = _Frame(origin, start_time)
    parts, grid = {}, None
    for role, name in names.items():
        if name is None:
            continue
        kinds, coords, arr = _coordinates(ds, ds[name], path, frame)
        this = _ordered(kinds, coords, arr, path, name)
        if grid is not None and (this[0] != grid[0] or not all(
                np.array_equal(a, b) for a, b in zip(this[1], grid[1]))):
            raise FieldError(f"'{path}': '{name}' is not on the grid of "
                             f"'{names['east']}'")
        grid = this
        parts[role] = this[2]
    assert grid is not None
    north, east, down = enu_to_ned(parts["east"], parts["north"], parts.get("up"))
    values = np.stack([north, east, np.broadcast_to(down, north.shape)])
    used = tuple(n for n in names.values() if n is not None)
    return GridData(grid[0], grid[1], values, (True, True, names["up"] is not None),
                    str(path), checksum(path), used)


def read_seabed(path, variable: str | None = None,
                origin: Origin | None = None) -> GridData:
    """A bathymetry grid as the depth of the bottom (m, positive down) on x/y.

    GEBCO's ``elevation`` (negative below sea level) is turned round; a variable named
    depth, or with ``positive: down``, is taken as it is.
    """
    path = Path(path)
    ds = open_dataset(path)
    name = variable
    if name is not None and name not in ds.data_vars:
        raise FieldError(f"'{path}' has no variable '{name}' (it has {_listing(ds)})")
    if name is None:
        name = next((str(n) for n in ds.data_vars
                     if str(n).lower() in ELEVATION_NAMES + DEPTH_NAMES), None)
    if name is None:
        raise FieldError(f"'{path}' has no elevation or depth variable (name it with "
                         f"seabed.variable); it has {_listing(ds)}")
    var = ds[name]
    kinds, coords, arr = _coordinates(ds, var, path, _Frame(origin, None))
    axes, cs, data = _ordered(kinds, coords, arr, path, name)
    if set(axes) - {"x", "y"}:
        raise FieldError(f"'{path}': the seabed '{name}' must be on horizontal axes "
                         f"only, not {', '.join(sorted(set(axes) - {'x', 'y'}))}")
    positive = str(var.attrs.get("positive", "")).lower()
    up = (positive == "up" or (positive != "down" and name.lower() in ELEVATION_NAMES))
    depth = -data if up else data
    return GridData(axes, cs, depth[None], (True,), str(path), checksum(path), (name,))


# ----------------------------------------------------------------- the mission's window
#: The window's margin around the mission's points: a fraction of their horizontal
#: span, at least MARGIN_MIN (m), so that a route may bend around what is in the way.
MARGIN_FRACTION = 0.5
MARGIN_MIN = {"x": 10.0, "y": 10.0, "z": 5.0}


#: The time window of a current that varies in time, s after the start: the plan is
#: kept within it (the clock's limit).
TIME_WINDOW = 3600.0


def mission_box(points, bounds) -> dict:
    """{axis: (lo, hi)} that a field's window covers for a mission: the bounding box of
    its boundary states and waypoints, widened by the margin, within its state limits;
    in time [0, TIME_WINDOW].

    Parameters
    ----------
    points : ndarray, shape (K, 3)
        Positions (NaN: a component a waypoint leaves free).
    bounds : ndarray, shape (3, 2)
        The mission's limits on x, y, z.
    """
    points = np.asarray(points, float)
    lo = np.nanmin(points, axis=0)
    hi = np.nanmax(points, axis=0)
    span = float(np.max(hi[:2] - lo[:2]))
    out = {"t": (0.0, TIME_WINDOW)}
    for i, a in enumerate("xyz"):
        m = max(MARGIN_FRACTION * (span if i < 2 else hi[2] - lo[2]), MARGIN_MIN[a])
        out[a] = (max(lo[i] - m, bounds[i][0]), min(hi[i] + m, bounds[i][1]))
    return out


def window_nodes(c: np.ndarray, lo: float, hi: float) -> tuple:
    """The window [lo, hi] clipped to the data, and the data nodes that the resampling
    reads (two beyond each end where the data has them).
    """
    lo, hi = max(lo, float(c[0])), min(hi, float(c[-1]))
    if not lo < hi:
        lo, hi = float(c[0]), float(c[-1])
    i0 = max(int(np.searchsorted(c, lo, side="right")) - 3, 0)
    i1 = min(int(np.searchsorted(c, hi, side="left")) + 3, len(c))
    return lo, hi, slice(i0, i1)


def missing_in_window(data: GridData, box: dict) -> str:
    """The first missing value (NaN: land) among the nodes a mission's window reads
    (:func:`window_nodes`), as a problem; "" where there is none. Cells marked missing
    are an error with their place, not a keep-out zone: a forecast's land mask is
    coarser than the coast a vehicle must keep off, which keep_out and seabed give.
    """
    given = np.asarray(data.components)
    sl = tuple(window_nodes(np.asarray(c, float), *box[a])[2]
               for a, c in zip(data.axes, data.coords))
    block = data.values[given][(slice(None),) + sl]
    if np.all(np.isfinite(block)):
        return ""
    at = np.argwhere(~np.isfinite(block))[0][1:]
    where = ", ".join(f"{a} = {np.asarray(c)[s][i]:g}" for a, c, s, i in
                      zip(data.axes, data.coords, sl, at))
    return (f"missing values (land or NaN) where the mission goes, first at {where}: "
            "cells marked missing are not planned through")
