"""Write the example data sets of ``configs/fields/`` with xarray and CF attributes.

    python scripts/make_fields.py            # into configs/fields/
    python scripts/make_fields.py --out DIR

* ``eddy.nc``: a Gaussian eddy on x/y in metres (north, east of the mission's origin),
  0.3 m/s at its fastest, 20 m across its core, turning anticlockwise seen from above;
* ``tidal_channel.nc``: a tidal stream along a channel on longitude/latitude with a
  time axis: 0.5 m/s at full flood, slack water at 06:00 and 18:00, running north-east
  along the channel and slower at its banks (a semi-diurnal tide turning every six
  hours);
* ``seamount.nc``: GEBCO-style ``elevation`` (negative below sea level) on
  longitude/latitude: a 30 m deep plain with a seamount rising to 7 m below the
  surface;
* ``harbour.nc``: a ``depth`` grid (positive down) on x/y, the bed of a harbour basin
  sloping from 6 m at the quay to 10 m.

The files are small (a few kB each) and committed; a test checks that this script
writes the same values.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

#: The origin of the missions on longitude/latitude (configs/tidal_*.yaml, seamount).
ORIGIN = {"lat": 50.80, "lon": -1.10}


def _lonlat_axes(lat, lon):
    import xarray as xr

    return {"lat": xr.Variable("lat", lat, {"standard_name": "latitude",
                                            "units": "degrees_north"}),
            "lon": xr.Variable("lon", lon, {"standard_name": "longitude",
                                            "units": "degrees_east"})}


def eddy():
    import xarray as xr

    x = np.linspace(-40.0, 100.0, 29)
    y = np.linspace(-60.0, 60.0, 25)
    X, Y = np.meshgrid(x, y, indexing="ij")
    xc, yc, R = 30.0, 8.0, 20.0
    # v_theta(r) = U (r / R) exp((1 - (r / R)^2) / 2): U at r = R
    rx, ry = (X - xc) / R, (Y - yc) / R
    g = 0.3 * np.exp(0.5 * (1.0 - rx * rx - ry * ry))
    north, east = -g * ry, g * rx     # anticlockwise seen from above (z down: x to y)
    attrs = {"units": "m s-1"}
    return xr.Dataset(
        {"uo": (("x", "y"), east.astype(np.float32),
                {**attrs, "standard_name": "eastward_sea_water_velocity"}),
         "vo": (("x", "y"), north.astype(np.float32),
                {**attrs, "standard_name": "northward_sea_water_velocity"})},
        coords={"x": ("x", x, {"units": "m", "long_name": "north of the origin"}),
                "y": ("y", y, {"units": "m", "long_name": "east of the origin"})},
        attrs={"title": "auvplan example: a Gaussian eddy", "Conventions": "CF-1.8"})


def tidal_channel():
    import xarray as xr

    lat = ORIGIN["lat"] + np.linspace(-0.0012, 0.0012, 13)
    lon = ORIGIN["lon"] + np.linspace(-0.0018, 0.0018, 13)
    hours = np.arange(0.0, 13.0, 1.0)
    t = np.datetime64("2026-06-21T00:00:00") + (hours * 3600).astype("timedelta64[s]")
    LAT, LON = np.meshgrid(lat, lon, indexing="ij")
    # across the channel (north-west to south-east), the banks at +-1.2e-3 degrees
    across = ((LAT - ORIGIN["lat"]) - (LON - ORIGIN["lon"]) * 0.63) / 0.0015
    profile = np.clip(1.0 - 0.5 * across ** 2, 0.2, 1.0)
    # 0.5 m/s at full flood (03:00), slack at 06:00, ebb at 09:00: cos over 12 hours
    speed = 0.5 * np.cos(2.0 * np.pi * (hours - 3.0) / 12.0)[:, None, None] * profile
    east = speed * np.cos(np.pi / 4)
    north = speed * np.sin(np.pi / 4)
    attrs = {"units": "m s-1"}
    return xr.Dataset(
        {"uo": (("time", "lat", "lon"), east.astype(np.float32),
                {**attrs, "standard_name": "eastward_sea_water_velocity"}),
         "vo": (("time", "lat", "lon"), north.astype(np.float32),
                {**attrs, "standard_name": "northward_sea_water_velocity"})},
        coords={"time": ("time", t, {"standard_name": "time"}), **_lonlat_axes(lat, lon)},
        attrs={"title": "auvplan example: a tidal channel", "Conventions": "CF-1.8"})


def seamount():
    import xarray as xr

    lat = ORIGIN["lat"] + np.linspace(-0.0004, 0.0008, 25)
    lon = ORIGIN["lon"] + np.linspace(-0.0006, 0.0012, 25)
    LAT, LON = np.meshgrid(lat, lon, indexing="ij")
    # the summit 35 m north and 35 m east of the origin, 23 m high, 25 m across
    dn = (LAT - ORIGIN["lat"]) * 111_200.0 - 35.0
    de = (LON - ORIGIN["lon"]) * 111_200.0 * np.cos(np.radians(ORIGIN["lat"])) - 35.0
    elevation = -30.0 + 23.0 * np.exp(-(dn * dn + de * de) / (2 * 12.5 ** 2))
    return xr.Dataset(
        {"elevation": (("lat", "lon"), elevation.astype(np.float32),
                       {"units": "m", "standard_name": "height_above_mean_sea_level",
                        "positive": "up"})},
        coords=_lonlat_axes(lat, lon),
        attrs={"title": "auvplan example: a seamount (GEBCO-style)",
               "Conventions": "CF-1.8"})


def harbour():
    import xarray as xr

    x = np.linspace(-10.0, 40.0, 11)
    y = np.linspace(-15.0, 15.0, 7)
    X, _ = np.meshgrid(x, y, indexing="ij")
    depth = 6.0 + 4.0 * (X - x[0]) / (x[-1] - x[0])
    return xr.Dataset(
        {"depth": (("x", "y"), depth.astype(np.float32),
                   {"units": "m", "positive": "down",
                    "standard_name": "sea_floor_depth_below_sea_surface"})},
        coords={"x": ("x", x, {"units": "m"}), "y": ("y", y, {"units": "m"})},
        attrs={"title": "auvplan example: a harbour basin", "Conventions": "CF-1.8"})


FIELDS = {"eddy.nc": eddy, "tidal_channel.nc": tidal_channel, "seamount.nc": seamount,
          "harbour.nc": harbour}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "configs" / "fields")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name, make in FIELDS.items():
        ds = make()
        path = args.out / name
        encoding = {v: {"zlib": True, "complevel": 4} for v in ds.data_vars}
        ds.to_netcdf(path, engine="h5netcdf", encoding=encoding)
        print(f"{path} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
