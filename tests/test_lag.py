"""Thrusters that take time: a first-order lag u' = (c - u) / T_c in the one physics
(docs/model.md section 2b). The command c is what both methods plan; the actual thrust
u is a state.
"""
import dataclasses

import h5py
import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from scipy.integrate import solve_ivp

from auvplan.analysis.verify import verify
from auvplan.cli import cli
from auvplan.config.loader import PAPER_VEHICLE, load_mission_text, with_overrides
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.stpp.method import solve_stpp
from auvplan.model.vehicle import VehicleModel
from auvplan.numerics.flight import fly
from auvplan.outputs.hdf5 import read_result, write_result

#: N = 100, from two of the four cold starts (nlp.starts: those that converge on all
#: four lags; the whole search is test_suite.py's): tilt+++ ran to its cap at T_c =
#: 0.25 s and tilt+-+ wandered 273 iterations at 0.1 s: 34 of the starts' 39 s
GRID = {"nodes": 100, "starts": ["line", "tilt++0"]}


def _mission(time_constant=None, **keys):
    vehicle = dict(PAPER_VEHICLE)
    if time_constant is not None:
        vehicle["time_constant"] = time_constant
    data = {"name": "lag", "vehicle": vehicle, "final_state": {"x": 5, "y": 3},
            "nlp": GRID, "stpp": {"starts": 2}, **keys}
    return load_mission_text(yaml.safe_dump(data), "lag.yaml")


def test_the_lag_is_the_analytic_first_order_response():
    """A constant command on an arc: u(t) = c + (u_a - c) exp(-t / T_c). The lagged
    model flown with DOP853 ends where the still-water model does when it is given that
    thrust as a function of time (an independent integration), to 1e-8.
    """
    lagged = _mission(0.4).vehicle
    ideal = dataclasses.replace(lagged, time_constant=np.zeros(6))
    model, plain = VehicleModel(lagged), VehicleModel(ideal)
    assert model.nx == 18 and plain.nx == 12
    commands = np.array([[20.0, -10.0, 50.0, 5.0, -5.0, 2.0], [-20.0, 20.0, 0.0, -5.0, 5.0, 0.0]])
    durations = [3.0, 2.5]
    u0 = np.array([0.0, 5.0, 10.0, 0.0, 1.0, -1.0])
    x0 = np.concatenate([np.zeros(12), u0])
    xf = fly(model, [(d, c, c) for d, c in zip(durations, commands)], x0, 1e-11, 1e-13)
    T_c, chi, ua = 0.4, np.zeros(12), u0
    for d, c in zip(durations, commands):
        thrust = lambda t, c=c, ua=ua: c + (ua - c) * np.exp(-t / T_c)  # noqa: E731
        sol = solve_ivp(lambda t, y, thrust=thrust: plain.rhs_array(y, thrust(t)), (0, d), chi,
                        method="DOP853", rtol=1e-11, atol=1e-13)
        chi, ua = sol.y[:, -1], thrust(d)
    np.testing.assert_allclose(xf[:12], chi, rtol=0, atol=1e-8)
    np.testing.assert_allclose(xf[12:], ua, rtol=0, atol=1e-8)


@pytest.fixture(scope="module")
def lagged_nlps():
    """The paper mission at N = 100 without a lag and with T_c = 0.5, 0.25, 0.1 s (the
    lag's mode 1 / T_c within Heun's stability bound on that grid: h / T_c <= 1.3).
    """
    return {tc: solve_nlp(_mission(tc)) for tc in (None, 0.5, 0.25, 0.1)}


def test_a_lagged_vehicle_is_slower_and_tends_to_the_ideal_one(lagged_nlps):
    T = {tc: r.final_time for tc, r in lagged_nlps.items()}
    assert all(r.converged for r in lagged_nlps.values())
    assert T[0.5] > T[0.25] > T[0.1] > T[None]          # monotone in T_c
    # and -> the ideal T as T_c -> 0: the excess falls at least in proportion to T_c
    assert T[0.1] - T[None] < 0.25 * (T[0.5] - T[None])
    assert T[0.1] == pytest.approx(T[None], rel=1e-2)


def test_stpp_with_a_lag_re_flies_through_it(lagged_nlps, tmp_path):
    """STPP_2 from the lagged NLP: the plan (commands) flown through the lag meets the
    target to 1e-9 (verify, and read back from its file); the NLP bounds it; the file
    holds the command and the actual thrust.
    """
    mission = _mission(0.5)
    nlp = lagged_nlps[0.5]
    plan = solve_stpp(mission, with_overrides(mission.stpp, switches=2), nlp=nlp)
    assert plan.converged and plan.terminal_error < 1e-9
    assert nlp.final_time <= plan.final_time * (1 + 1e-3)
    assert verify(plan).terminal_error < 1e-9
    path = write_result(tmp_path / "lag.h5", plan)
    back = read_result(path)
    np.testing.assert_array_equal(back.state, plan.state)
    assert verify(back).terminal_error < 1e-9
    with h5py.File(path) as fh:
        assert fh["trajectory/state"].shape[1] == 12
        actual = fh["trajectory/actual_thrust"][()]
    np.testing.assert_array_equal(actual, plan.state[:, 12:])
    assert np.all(actual[0] == 0.0)                       # initial_thrust: zeros
    # the thrust lags the command: at the first switch it has not reached it yet
    k = np.searchsorted(plan.time, plan.durations[0]) - 1
    assert np.any(np.abs(actual[k + 2] - plan.control[k + 2]) > 1.0)
    # flown as if the thrusters were ideal, the plan misses
    ideal = dataclasses.replace(mission, vehicle=dataclasses.replace(
        mission.vehicle, time_constant=np.zeros(6)))
    assert verify(dataclasses.replace(plan, state=plan.state[:, :12], mission=ideal)
                  ).position_error > 0.05


def test_the_initial_thrust_is_where_the_lag_starts(lagged_nlps):
    """A vehicle already pushing forward at t = 0 (X = 20 N) reaches the target sooner
    than one whose thrusters start from zero.
    """
    mission = _mission(0.5, initial_thrust=[20, 20, 0, 0, 0, 0])
    res = solve_nlp(mission)
    assert res.converged and res.final_time < lagged_nlps[0.5].final_time
    np.testing.assert_array_equal(res.state[0, 12:], [20, 20, 0, 0, 0, 0])


@pytest.mark.parametrize("extra,problem", [
    ({"time_constant": -0.1}, "vehicle.time_constant.0: must be positive, not -0.1"),
    ({"time_constant": [0.1, 0.2]}, "vehicle.time_constant: must have 6 entries"),
])
def test_bad_time_constants_are_one_line_errors(tmp_path, extra, problem):
    vehicle = dict(PAPER_VEHICLE, **extra)
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({"vehicle": vehicle, "final_state": {"x": 1}}))
    res = CliRunner().invoke(cli, ["validate", str(path)])
    assert res.exit_code == 2
    assert problem in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_initial_thrust_needs_a_lag_and_the_bounds(tmp_path):
    path = tmp_path / "m.yaml"
    for vehicle, thrust, problem in (
            ("paper-auv", [1, 0, 0, 0, 0, 0], "initial_thrust: needs a vehicle with a "
                                              "thruster lag"),
            (dict(PAPER_VEHICLE, time_constant=0.3), [30, 0, 0, 0, 0, 0],
             "initial_thrust.0: X = 30 is outside its bounds [-20, 20]")):
        path.write_text(yaml.safe_dump({"vehicle": vehicle, "final_state": {"x": 1},
                                        "initial_thrust": thrust}))
        res = CliRunner().invoke(cli, ["validate", str(path)])
        assert res.exit_code == 2 and problem in res.stderr, res.stderr


def test_per_thruster_time_constants_round_trip(tmp_path):
    """On a thruster vehicle the lag is given per thruster; the resolved mission keeps
    it there and reads back equal; the vehicle key and the thrusters' are exclusive.
    """
    from conftest import CONFIGS

    data = yaml.safe_load((CONFIGS / "octo_auv.yaml").read_text())
    for k, t in enumerate(data["thrusters"]):
        t["time_constant"] = 0.2 + 0.05 * k
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump({"vehicle": data, "final_state": {"x": 1}}))
    mission = load_mission_text(path.read_text(), str(path))
    np.testing.assert_allclose(mission.vehicle.time_constant, 0.2 + 0.05 * np.arange(8))
    assert load_mission_text(mission.to_yaml()) == mission
    assert VehicleModel(mission.vehicle).nx == 12 + 8
    data["time_constant"] = 0.3
    path.write_text(yaml.safe_dump({"vehicle": data, "final_state": {"x": 1}}))
    res = CliRunner().invoke(cli, ["validate", str(path)])
    assert res.exit_code == 2 and "not both" in res.stderr
