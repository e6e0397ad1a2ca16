"""Small data sets for the tests, written with xarray (CF attributes): good ones for the
physics and the methods, bad ones for the exact-message corpus (tests/data/bad).
"""
from pathlib import Path

import numpy as np


def _velocity(x, y, east, north, dims=("x", "y"), extra=None, **coords):
    import xarray as xr

    a = {"units": "m s-1"}
    return xr.Dataset(
        {"uo": (dims, east, {**a, "standard_name": "eastward_sea_water_velocity"}),
         "vo": (dims, north, {**a, "standard_name": "northward_sea_water_velocity"}),
         **(extra or {})},
        coords={"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"}), **coords})


def uniform_current(path: Path, north: float, east: float) -> Path:
    """A current the same everywhere, on x/y over [-40, 60] x [-40, 40] m."""
    x, y = np.linspace(-40.0, 60.0, 11), np.linspace(-40.0, 40.0, 9)
    _velocity(x, y, np.full((11, 9), east), np.full((11, 9), north)).to_netcdf(
        path, engine="h5netcdf")
    return path


def bad_fields(folder: Path) -> None:
    """The data sets that tests/data/bad's field cases read."""
    import xarray as xr

    folder = Path(folder)
    (folder / "not_a_dataset.nc").write_text("this is not NetCDF\n")
    x, y = np.linspace(-10.0, 20.0, 7), np.linspace(-10.0, 20.0, 7)
    ones = np.ones((7, 7))
    xr.Dataset({"temperature": (("x", "y"), 10 * ones), "salinity": (("x", "y"), 35 * ones)},
               coords={"x": x, "y": y}).to_netcdf(folder / "temperature.nc",
                                                  engine="h5netcdf")
    xs = x[[0, 2, 1, 3, 4, 5, 6]]
    _velocity(xs, y, 0.1 * ones, 0.1 * ones).to_netcdf(folder / "shuffled.nc",
                                                       engine="h5netcdf")
    _velocity(x, y, 0.1 * ones, 0.2 * ones).to_netcdf(folder / "small.nc", engine="h5netcdf")
    land = 0.1 * ones
    land[3, 2] = np.nan
    _velocity(x, y, land, land).to_netcdf(folder / "land.nc", engine="h5netcdf")
    lat = 50.8 + np.linspace(-0.001, 0.001, 5)
    lon = -1.1 + np.linspace(-0.001, 0.001, 5)
    t = np.datetime64("2026-06-21T00:00:00") + np.arange(0, 7 * 3600, 3600).astype(
        "timedelta64[s]")
    v = np.full((7, 5, 5), 0.2)
    xr.Dataset({"uo": (("time", "lat", "lon"), v, {"standard_name":
                                                  "eastward_sea_water_velocity"}),
                "vo": (("time", "lat", "lon"), v, {"standard_name":
                                                  "northward_sea_water_velocity"})},
               coords={"time": t, "lat": ("lat", lat, {"units": "degrees_north"}),
                       "lon": ("lon", lon, {"units": "degrees_east"})}).to_netcdf(
        folder / "tide.nc", engine="h5netcdf")
    xr.Dataset({"elevation": (("x", "y"), -10.0 * ones, {"positive": "up"})},
               coords={"x": x, "y": y}).to_netcdf(folder / "bed.nc", engine="h5netcdf")
