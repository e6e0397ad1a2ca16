"""Gridded currents, the seabed and keep-out zones (docs/model.md sections 2d-2e): the
data sets read into the mission's frame, the spline against SciPy's, the state equation
against an independent relative-velocity integration, the constraints' derivatives, and
the NLP holding them.
"""
import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from fields_data import uniform_current
from scipy.integrate import solve_ivp

from auvplan.config.fields import (
    GridData,
    Origin,
    enu_to_ned,
    local_plane,
    read_current,
    read_seabed,
)
from auvplan.config.loader import KeepOutZone, load_mission, load_mission_text
from auvplan.model.field import Evaluator, basis, fit, second_order
from auvplan.model.obstacles import PathConstraints, clearance
from auvplan.model.problem import Problem
from auvplan.model.vehicle import VehicleModel, rotation

NP = SimpleNamespace(abs=np.abs, name="numpy")


def _grid(axes, coords, values, components=(True, True, False)):
    return GridData(tuple(axes), tuple(coords), np.asarray(values, float), components,
                    "test", "0", ())


def _eddy_values(X, Y):
    """An analytic eddy: v_theta = U (r / R) exp((1 - r^2 / R^2) / 2), north and east."""
    rx, ry = (X - 20.0) / 15.0, (Y - 5.0) / 15.0
    g = 0.3 * np.exp(0.5 * (1.0 - rx * rx - ry * ry))
    return -g * ry, g * rx


def test_east_north_up_become_north_east_down():
    north, east, down = enu_to_ned(np.array([1.0]), np.array([2.0]), np.array([3.0]))
    assert (north[0], east[0], down[0]) == (2.0, 1.0, -3.0)
    n, e, d = enu_to_ned(np.array([1.0]), np.array([2.0]), None)
    assert d == 0.0


def test_the_local_plane_keeps_distances_to_the_stated_error():
    """docs/model.md section 2d: within 3.1 m of the ellipsoid's chord 10 km from a 45
    degree origin (WGS 84, computed through ECEF), and exact at the origin's scale.
    """
    o = Origin(45.0, 10.0)
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)

    def ecef(lat, lon):
        p, q = np.radians(lat), np.radians(lon)
        N = a / np.sqrt(1 - e2 * np.sin(p) ** 2)
        return np.array([N * np.cos(p) * np.cos(q), N * np.cos(p) * np.sin(q),
                         N * (1 - e2) * np.sin(p)])

    worst = 0.0
    for bearing in np.linspace(0, 2 * np.pi, 37):
        lat = 45.0 + 10_000 * np.cos(bearing) / 111_132.0
        lon = 10.0 + 10_000 * np.sin(bearing) / 78_847.0
        x, y = local_plane(lat, lon, o)
        worst = max(worst, abs(math.hypot(x, y) - np.linalg.norm(ecef(lat, lon)
                                                                 - ecef(45.0, 10.0))))
    assert worst < 3.1
    x, _ = local_plane(45.0 + 1e-4, 10.0, o)
    assert x == pytest.approx(11.1132, rel=1e-4)   # M(45 deg) = 6.3674e6 m per radian


def test_the_spline_is_scipys_natural_cubic_spline_on_the_datas_grid():
    """On a window of CAPACITY - 2 nodes the spline is the tensor natural cubic spline
    of the data: SciPy's CubicSpline(bc_type='natural') along y, then along x (the
    reference).
    """
    x, y = np.linspace(0.0, 70.0, 8), np.linspace(-35.0, 35.0, 8)
    X, Y = np.meshgrid(x, y, indexing="ij")
    north, east = _eddy_values(X, Y)
    field = fit(_grid("xy", (x, y), [north, east, 0 * X]), {"x": (0, 70), "y": (-35, 35)})
    assert field.notes == ()
    ev = Evaluator(field.structure, field.parameters.tolist())
    rng = np.random.default_rng(1)
    px, py = rng.uniform(0, 70, 200), rng.uniform(-35, 35, 200)
    values, grads = ev({"x": px, "y": py}, NP)
    from scipy.interpolate import CubicSpline

    ref = [CubicSpline(x, [CubicSpline(y, north[i], bc_type="natural")(b)
                           for i in range(len(x))], bc_type="natural")(a)
           for a, b in zip(px, py)]
    np.testing.assert_allclose(values[0], ref, atol=1e-12)
    full = Evaluator(field.structure, [np.array(v) for v in field.parameters])  # all sums
    v2, g2 = full({"x": px, "y": py}, NP)
    np.testing.assert_allclose(v2[1], values[1], atol=1e-14)
    np.testing.assert_allclose(g2[1]["y"], grads[1]["y"], atol=1e-14)
    one = ev({"x": 33.3, "y": -4.0}, SimpleNamespace(abs=abs, name="math"))
    assert one[0][0] == pytest.approx(float(full({"x": np.array(33.3), "y": np.array(-4.0)},
                                                 NP)[0][0]), abs=1e-14)


def test_the_basis_has_two_continuous_derivatives_and_sums_to_one():
    s = np.linspace(-3, 3, 6001)
    B, dB = basis(s, NP)
    assert np.all(B >= 0) and B[np.abs(s) >= 2].max() < 1e-30   # (rounding at |s| = 2)
    np.testing.assert_allclose(np.gradient(B, s), dB, atol=1e-5)
    t = np.random.default_rng(0).uniform(0, 1, 50)
    np.testing.assert_allclose(sum(basis(t - i, NP)[0] for i in range(-3, 4)), 1.0,
                               atol=1e-14)


def test_casadi_derivatives_of_the_field_are_the_numeric_ones():
    """The symbolic spline (CasADi, what the kernels compile) against the numeric one:
    value, gradient, and second derivatives (:func:`second_order`).
    """
    import casadi

    x, y = np.linspace(0.0, 70.0, 12), np.linspace(-35.0, 35.0, 9)
    X, Y = np.meshgrid(x, y, indexing="ij")
    north, _ = _eddy_values(X, Y)
    field = fit(_grid("xy", (x, y), [north], (True,)), {"x": (0, 70), "y": (-35, 35)})
    p = casadi.SX.sym("p", 2)
    ops = SimpleNamespace(abs=casadi.fabs, name="casadi")
    values, _ = Evaluator(field.structure, field.parameters.tolist())(
        {"x": p[0], "y": p[1]}, ops)
    F = casadi.Function("f", [p], [values[0], casadi.gradient(values[0], p),
                                   casadi.hessian(values[0], p)[0]])
    for point in ([12.3, 4.5], [50.0, -20.0], [0.5, 34.0]):
        v, g, H = (np.array(out) for out in F(point))
        v2, g2, H2 = second_order(field, np.array([point]))
        assert v.item() == pytest.approx(v2[0, 0], abs=1e-13)
        np.testing.assert_allclose(g.ravel(), g2[0, 0], atol=1e-13)
        np.testing.assert_allclose(H, H2[0, 0], atol=1e-12)


def _paper_in(field):
    return VehicleModel(load_mission().vehicle, None, field)


def test_the_state_equation_in_a_field_is_the_relative_velocity_equation():
    """docs/model.md section 2d: with nu over ground, nu' carries the rate of the
    current the vehicle meets, R^T (dv_c/dt + (dv_c/dp) p'). Integrated here on its own
    instead, state (eta, nu_r), eta' = J (nu_r + (R^T v_c(p, t), 0)) and the still-water
    dynamics for nu_r (no derivative of the field anywhere), through an analytic eddy
    whose strength grows in time; both agree to the integration tolerance.
    """
    x, y = np.linspace(-30.0, 70.0, 11), np.linspace(-45.0, 55.0, 11)
    t = np.linspace(0.0, 50.0, 6)
    T, X, Y = np.meshgrid(t, x, y, indexing="ij")
    north, east = _eddy_values(X, Y)
    grow = 1.0 + T / 50.0
    field = fit(_grid("txy", (t, x, y), [north * grow, east * grow, 0 * X]),
                {"t": (0, 50), "x": (-30, 70), "y": (-45, 55)})
    model = _paper_in(field)
    assert model.clock == 12 and model.nx == 13
    still = VehicleModel(load_mission().vehicle)
    taus = np.random.default_rng(3).uniform(-8, 8, size=(4, 6))

    def water(eta, tt):
        values, _ = Evaluator(field.structure, field.parameters.tolist())(
            {"x": eta[0], "y": eta[1], "t": tt}, SimpleNamespace(abs=abs, name="math"))
        return np.array([values[0], values[1], 0.0])

    def relative(tt, yy):
        eta, nu_r = yy[:6], yy[6:]
        f = still.rhs_array(np.concatenate([eta, nu_r]), taus[min(int(tt // 3.0), 3)])
        return np.concatenate([f[:3] + water(eta, tt), f[3:]])

    eta0 = np.array([5.0, 2.0, 1.0, 0.1, -0.1, 0.4])
    nu_r0 = np.array([0.3, -0.1, 0.05, 0.02, 0.01, -0.05])
    R = np.array(rotation(*eta0[3:]))
    chi0 = np.concatenate([eta0, nu_r0 + np.concatenate([R.T @ water(eta0, 0.0),
                                                         np.zeros(3)]), [0.0]])
    sol = solve_ivp(relative, (0.0, 12.0), np.concatenate([eta0, nu_r0]), method="DOP853",
                    rtol=1e-11, atol=1e-13, max_step=3.0, t_eval=[12.0])
    from auvplan.numerics.flight import fly

    xf = fly(model, [(3.0, taus[k], taus[k]) for k in range(4)], chi0, 1e-11, 1e-13)
    np.testing.assert_allclose(xf[:6], sol.y[:6, -1], atol=1e-8)
    np.testing.assert_allclose(model.relative_velocity(xf)[0], sol.y[6:, -1], atol=1e-8)
    assert xf[12] == pytest.approx(12.0, abs=1e-9)   # the clock


def test_a_uniform_field_is_the_constant_current(tmp_path):
    """A data set with the same velocity everywhere gives the state equation of the
    constant current: the same numbers at random states (to rounding).
    """
    path = uniform_current(tmp_path / "u.nc", north=0.12, east=-0.07)
    text = {"vehicle": "paper-auv", "final_state": {"x": 5, "y": 3},
            "current": {"file": str(path)}}
    field_mission = load_mission_text(yaml.safe_dump(text), str(tmp_path / "m.yaml"))
    p_field = Problem.from_mission(field_mission)
    p_const = Problem.from_mission(dataclasses.replace(
        field_mission, current_field=None, current=np.array([0.12, -0.07, 0.0])))
    rng = np.random.default_rng(2)
    X = rng.normal(size=(12, 40)) * np.array([2, 2, 2, .3, .3, 3, .5, .5, .5, .2, .2, .2])[
        :, None]   # positions inside the window
    U = rng.normal(size=(6, 40))
    np.testing.assert_allclose(p_field.model.rhs_array(X, U), p_const.model.rhs_array(X, U),
                               atol=1e-13)
    # the window is a limit of the position (the data's extent around the mission)
    assert p_field.chi_min[0] == pytest.approx(-10.0) and p_field.chi_max[1] <= 40.0


def test_a_data_set_on_longitude_latitude_lands_in_the_local_frame(tmp_path):
    """uo/vo found by standard_name on lat/lon with a depth axis positive up (turned
    round) and a time axis placed by start_time.
    """
    import xarray as xr

    lat = 50.8 + np.linspace(-0.001, 0.001, 5)
    lon = -1.1 + np.linspace(-0.002, 0.002, 6)
    elev = np.array([0.0, -5.0, -10.0])
    times = np.datetime64("2026-06-21T00:00") + np.arange(3).astype("timedelta64[h]")
    east = np.broadcast_to(np.array([0.1, 0.2, 0.3])[None, :, None, None], (3, 3, 5, 6))
    ds = xr.Dataset({"a": (("time", "z", "lat", "lon"), east,
                           {"standard_name": "eastward_sea_water_velocity"}),
                     "b": (("time", "z", "lat", "lon"), 0 * east,
                           {"standard_name": "northward_sea_water_velocity"})},
                    coords={"time": times, "z": ("z", elev, {"positive": "up"}),
                            "lat": ("lat", lat, {"units": "degrees_north"}),
                            "lon": ("lon", lon, {"units": "degrees_east"})})
    ds.to_netcdf(tmp_path / "g.nc", engine="h5netcdf")
    grid = read_current(tmp_path / "g.nc", origin=Origin(50.8, -1.1),
                        start_time=np.datetime64("2026-06-21T01:00"))
    assert grid.axes == ("t", "z", "x", "y") and grid.variables == ("a", "b")
    np.testing.assert_allclose(grid.coords[0], [-3600.0, 0.0, 3600.0])
    np.testing.assert_allclose(grid.coords[1], [0.0, 5.0, 10.0])      # depth, down
    assert grid.coords[2][0] == pytest.approx(-111.2, abs=0.2)        # north, m
    assert grid.values[1, 0, :, 0, 0].tolist() == pytest.approx([0.1, 0.2, 0.3])  # east


def test_gebco_elevation_is_turned_into_depth(tmp_path):
    import xarray as xr

    x, y = np.linspace(0, 10, 3), np.linspace(0, 10, 4)
    xr.Dataset({"elevation": (("x", "y"), -np.full((3, 4), 12.0))},
               coords={"x": x, "y": y}).to_netcdf(tmp_path / "e.nc", engine="h5netcdf")
    grid = read_seabed(tmp_path / "e.nc")
    assert grid.axes == ("x", "y") and np.all(grid.values == 12.0)


def test_the_clearance_rows_have_exact_derivatives():
    """g, dg/dp and d2g/dp2 of the seabed and the zones (central differences, in units
    of their truncation error), and the Pyomo-ready expressions give the same g.
    """
    x, y = np.linspace(-10, 30, 9), np.linspace(-20, 20, 9)
    X, Y = np.meshgrid(x, y, indexing="ij")
    bed = fit(_grid("xy", (x, y), [20 - 8 * np.exp(-((X - 10) ** 2 + Y ** 2) / 60)], (True,)),
              {"x": (-10, 30), "y": (-20, 20)}, own_grid=True)
    zones = (KeepOutZone(3, 1, 1.5), KeepOutZone(8, -2, 2.0, 1.0, 4.0),
             KeepOutZone(5, 5, 1.0, -math.inf, 3.0))
    rows = PathConstraints(bed, 2.0, zones)
    P = np.random.default_rng(5).uniform([-5, -10, 0], [25, 10, 6], size=(30, 3))
    g, J, H = rows.evaluate(P)
    h = 1e-5
    for i in range(3):
        d = np.zeros(3)
        d[i] = h
        gp, Jp, _ = rows.evaluate(P + d)
        gm, Jm, _ = rows.evaluate(P - d)
        np.testing.assert_allclose((gp - gm) / (2 * h), J[:, :, i], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose((Jp - Jm) / (2 * h), H[:, :, :, i], rtol=1e-5, atol=1e-5)
    ops = SimpleNamespace(abs=abs, name="math")
    for k in range(5):
        np.testing.assert_allclose(rows.expressions(list(P[k]), ops), g[k], atol=1e-12)


def test_the_rounded_zone_contains_the_cylinder():
    """The rounded shape of a zone over a depth range holds its cylinder: g >= 0 on a
    dense sample of the solid cylinder (so a node outside the rounded shape is outside
    the true one).
    """
    zone = KeepOutZone(0.0, 0.0, 2.0, 1.0, 5.0)
    rows = PathConstraints(None, 0.0, (zone,))
    r, a, z = np.meshgrid(np.linspace(0, 2, 21), np.linspace(0, 2 * np.pi, 13),
                          np.linspace(1, 5, 21))
    P = np.column_stack([(r * np.cos(a)).ravel(), (r * np.sin(a)).ravel(), z.ravel()])
    g, _, _ = rows.evaluate(P)
    assert g.min() >= -1e-12
    assert clearance(SimpleNamespace(seabed=None, altitude=0.0, keep_out=(zone,)),
                     P)[0] > 0


@pytest.fixture(scope="module")
def pile():
    """The paper mission with a pile of 0.6 m radius on its straight line, NLP at N = 120
    (no field: the kernels of the other tests).
    """
    base = {"vehicle": "paper-auv", "name": "pile", "final_state": {"x": 5, "y": 3},
            "nlp": {"nodes": 120}}
    free = load_mission_text(yaml.safe_dump(base), "pile.yaml")
    piled = load_mission_text(yaml.safe_dump(
        {**base, "keep_out": [{"x": 2.5, "y": 1.5, "radius": 0.6}]}), "pile.yaml")
    from auvplan.methods.nlp.method import solve_nlp

    return solve_nlp(free), solve_nlp(piled), Problem.from_mission(piled)


def test_the_nlp_goes_round_a_pile(pile):
    free, piled, problem = pile
    assert free.converged and piled.converged
    nodes = np.asarray(piled.state)[:, :3]
    g, _, _ = PathConstraints.of(problem).evaluate(nodes)
    assert g.max() <= 1e-7                                   # every node clear
    assert np.hypot(*(np.asarray(free.state)[:, :2] - [2.5, 1.5]).T).min() < 0.6
    assert piled.final_time > free.final_time                # the detour costs time
    from auvplan.analysis.verify import verify

    v = verify(piled, problem)
    assert v.state_violation < 2e-2   # between nodes, within the flight error


@pytest.mark.slow
def test_over_long_transits_the_time_per_metre_is_zermelos():
    """docs/model.md section 2d, "The kinematic limit": in a uniform current c the
    time-optimal transit's time per metre, between 20 m and 40 m, is the kinematic
    (Zermelo) one at the vehicle's cruise speed through the water V, 1 / s with
    s = c.u + sqrt(V^2 - |c|^2 + (c.u)^2), V measured the same way in still water; and
    what the start and the stop cost beyond the kinematic time stays within the still
    water's overhead plus the time to take up and shed the current (|c| / V of it).
    """
    from auvplan.methods.nlp.method import solve_nlp

    def T(d, c):
        text = {"vehicle": "paper-auv", "name": "z", "final_state": {"x": d},
                "current": {"x": float(c[0]), "y": float(c[1])}, "nlp": {"nodes": int(10 * d)}}
        r = solve_nlp(load_mission_text(yaml.safe_dump(text), "z.yaml"))
        assert r.converged
        return r.final_time

    still = {d: T(d, (0.0, 0.0)) for d in (20.0, 40.0)}
    V = 20.0 / (still[40.0] - still[20.0])
    overhead = still[40.0] - 40.0 / V
    u = np.array([1.0, 0.0])
    for c in (np.array([0.15, 0.0]), np.array([0.0, 0.15])):   # following, across
        s = c @ u + math.sqrt(V ** 2 - c @ c + (c @ u) ** 2)
        times = {d: T(d, c) for d in (20.0, 40.0)}
        per_metre = (times[40.0] - times[20.0]) / 20.0
        assert per_metre == pytest.approx(1.0 / s, rel=0.01)
        assert times[40.0] - 40.0 / s <= overhead * (1.0 + np.linalg.norm(c) / V)


def test_a_zarr_store_is_read_like_netcdf(tmp_path):
    import xarray as xr

    x, y = np.linspace(0, 20, 5), np.linspace(-10, 10, 5)
    ds = xr.Dataset({"water_u": (("x", "y"), np.full((5, 5), 0.2)),
                     "water_v": (("x", "y"), np.full((5, 5), -0.1))},
                    coords={"x": x, "y": y})
    ds.to_zarr(tmp_path / "c.zarr", consolidated=False)
    grid = read_current(tmp_path / "c.zarr")
    assert grid.variables == ("water_u", "water_v")
    assert grid.values[0, 0, 0] == pytest.approx(-0.1) and grid.values[1, 0, 0] == 0.2
    assert len(grid.sha256) == 64


def test_a_leg_against_a_current_faster_than_the_vehicle_is_named_before_any_solve():
    """A waypoint 3 m upstream in a current faster than the paper's vehicle can swim
    (its steady-speed bound, 1.03 m/s): the mission is infeasible before any solve, and
    the message names the leg, the current and the speed (docs/methods.md, "Missions
    that cannot be flown"); in a gridded current too.
    """
    from auvplan.model.reach import legs_unreachable, steady_speed

    text = {"vehicle": "paper-auv", "name": "up", "initial_state": {"x": 0},
            "waypoints": [{"x": -3, "y": 0, "z": 0}], "final_state": {"x": 5},
            "current": {"x": 1.5}}
    problem = Problem.from_mission(load_mission_text(yaml.safe_dump(text), "up.yaml"))
    reason = legs_unreachable(problem)
    assert reason.startswith("leg 1 (from the start to waypoint 1): the current (1.5 m/s)")
    assert f"{steady_speed(problem):.3g} m/s" in reason and "upstream" in reason


def test_a_gridded_current_against_the_leg_is_named(tmp_path):
    path = uniform_current(tmp_path / "fast.nc", north=1.5, east=0.0)
    text = {"vehicle": "paper-auv", "name": "up", "initial_state": {"x": 0},
            "waypoints": [{"x": -3, "y": 0, "z": 0}], "final_state": {"x": 5},
            "current": {"file": str(path)}}
    from auvplan.model.reach import legs_unreachable

    problem = Problem.from_mission(load_mission_text(yaml.safe_dump(text), "up.yaml"))
    reason = legs_unreachable(problem)
    assert reason.startswith("leg 1 (from the start to waypoint 1): the current is faster")
    assert "1.5 m/s at its slowest" in reason


@pytest.mark.slow
def test_flights_in_a_forecast_ensemble_fly_each_vehicle_in_its_member(tmp_path):
    """`fly --current-ensemble`: vehicle k in member k mod M. A plan made in a uniform
    forecast, flown open loop by exact copies of the vehicle (no spread) in an ensemble
    of that forecast and one 0.05 m/s stronger: the first member's vehicles miss as the
    plan's own re-flight does (verify), the second's are carried off by about 0.05 m/s
    over T.
    """
    from auvplan.analysis.montecarlo import Perturbation, fly
    from auvplan.methods.nlp.method import solve_nlp

    same = uniform_current(tmp_path / "a.nc", north=0.1, east=0.0)
    strong = uniform_current(tmp_path / "b.nc", north=0.15, east=0.0)
    text = {"vehicle": "paper-auv", "name": "e", "final_state": {"x": 5, "y": 3},
            "current": {"file": str(same)}, "nlp": {"nodes": 80}}
    plan = solve_nlp(load_mission_text(yaml.safe_dump(text), str(tmp_path / "e.yaml")))
    assert plan.converged
    row = fly([plan], 4, Perturbation(spread=0.0, ensemble=(str(same), str(strong))),
              controller="none")[0]
    miss = row.raw["open_loop"]["position"]
    from auvplan.analysis.verify import verify

    np.testing.assert_allclose(miss[::2], verify(plan).position_error, atol=1e-6)
    assert np.all(miss[1::2] > 0.5 * 0.05 * plan.final_time)


def test_the_example_data_sets_are_what_the_script_writes(tmp_path):
    """configs/fields/ holds what scripts/make_fields.py writes (the values; the files
    are small and committed).
    """
    import importlib.util

    import xarray as xr
    from conftest import CONFIGS

    spec = importlib.util.spec_from_file_location(
        "make_fields", CONFIGS.parent / "scripts" / "make_fields.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.main(["--out", str(tmp_path)])
    for name in module.FIELDS:
        with xr.open_dataset(tmp_path / name) as new, \
                xr.open_dataset(CONFIGS / "fields" / name) as committed:
            xr.testing.assert_identical(new, committed)


def test_stpp_goes_round_a_pile(pile):
    """STPP_3 from the NLP round the pile: converged, and its dense re-flight keeps out
    of the pile (verify's state-limit check, tolerance 1e-3 m).
    """
    from auvplan.analysis.verify import verify
    from auvplan.config.loader import with_overrides
    from auvplan.methods.stpp.method import solve_stpp

    _, piled, problem = pile
    mission = problem.require_mission()
    plan = solve_stpp(mission, with_overrides(mission.stpp, switches=3), nlp=piled)
    assert plan.converged
    assert piled.final_time < plan.final_time < 1.1 * piled.final_time
    v = verify(plan, problem)
    assert v.state_violation <= 1e-3 and v.terminal_error < 1e-6
