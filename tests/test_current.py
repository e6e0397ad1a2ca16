"""An ocean current in the one physics (docs/model.md section 2a): the model, both
methods, verify, the files and the missions it makes hopeless.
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
from auvplan.config.loader import load_mission, load_mission_text, with_overrides
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.result import NOT_SOLVED
from auvplan.methods.stpp.method import solve_stpp
from auvplan.model.vehicle import VehicleModel, rotation
from auvplan.numerics.flight import fly
from auvplan.outputs.hdf5 import read_result, write_result

RTOL, ATOL = 1e-10, 1e-12


def _mission(current, **keys):
    text = yaml.safe_dump({"vehicle": "paper-auv", "name": "c", "final_state": {"x": 5, "y": 3},
                           "current": dict(zip("xyz", map(float, current))), **keys})
    return load_mission_text(text, "current.yaml")


def test_a_vehicle_at_rest_in_the_water_drifts_with_the_current():
    """Zero thrust, neutral buoyancy (W = B, r_B = r_G): nu_r = 0 stays 0, the attitude
    stays, and the position moves with the water, x(t) = x_0 + v_c t (DOP853 at rtol
    1e-10: the error is measured in units of the tolerance, rtol |x| + atol).
    """
    base = load_mission().vehicle
    vehicle = dataclasses.replace(base, buoyancy=base.weight,
                                  center_of_buoyancy=base.center_of_gravity.copy())
    vc = np.array([0.3, -0.2, 0.1])
    model = VehicleModel(vehicle, vc)
    eta0 = np.array([1.0, -2.0, 3.0, 0.2, -0.3, 2.0])
    chi0 = np.concatenate([eta0, model.water_velocity(list(eta0)), np.zeros(3)])
    T = 20.0
    xf = fly(model, [(T, np.zeros(6), np.zeros(6))], chi0, RTOL, ATOL)
    expected = np.concatenate([eta0[:3] + vc * T, eta0[3:], chi0[6:]])
    err = np.abs(xf - expected) / (RTOL * np.abs(expected) + ATOL)
    assert err.max() < 10.0
    np.testing.assert_allclose(model.relative_velocity(xf), 0.0, atol=1e-10)


def test_the_ground_velocity_model_is_the_relative_velocity_equation():
    """The model's state is over ground; docs/model.md section 2a derives it from
    M nu_r' + C(nu_r) nu_r + D(nu_r) nu_r + g = tau, eta' = J nu_r + (v_c, 0). Here that
    equation is integrated on its own (state (eta, nu_r)) under a thrust programme
    that spins the paper's vehicle (r_G != 0: the rigid-body Coriolis coupling
    matters); both agree to the integration tolerance.
    """
    mission = load_mission()
    vc = np.array([0.25, 0.15, -0.05])
    model = VehicleModel(mission.vehicle, vc)
    still = VehicleModel(mission.vehicle)
    rng = np.random.default_rng(4)
    taus = rng.uniform(mission.vehicle.thrust_min, mission.vehicle.thrust_max, size=(4, 6))

    def relative(t, y):
        eta, nu_r = y[:6], y[6:]
        k = min(int(t // 2.0), 3)
        # the still-water right-hand side at nu_r is M^-1 (tau - C nu_r - D nu_r - g)
        f = still.rhs_array(np.concatenate([eta, nu_r]), taus[k])
        return np.concatenate([f[:6] + np.concatenate([vc, np.zeros(3)]), f[6:]])

    eta0 = np.array([0.0, 0.0, 1.0, 0.1, 0.2, -0.5])
    nu_r0 = np.array([0.2, -0.1, 0.05, 0.05, -0.02, 0.1])
    R = np.array(rotation(*eta0[3:]))
    chi0 = np.concatenate([eta0, nu_r0 + np.concatenate([R.T @ vc, np.zeros(3)])])
    ref = chi0[:6], nu_r0
    sol = solve_ivp(relative, (0, 8.0), np.concatenate(ref), method="DOP853", rtol=1e-11,
                    atol=1e-13, max_step=2.0, t_eval=[8.0])
    xf = fly(model, [(2.0, taus[k], taus[k]) for k in range(4)], chi0, 1e-11, 1e-13)
    np.testing.assert_allclose(xf[:6], sol.y[:6, -1], rtol=0, atol=1e-8)
    np.testing.assert_allclose(model.relative_velocity(xf)[0], sol.y[6:, -1], rtol=0,
                               atol=1e-8)


@pytest.fixture(scope="module")
def transits():
    """The paper mission (5 m x, 3 m y, rest to rest over ground) in still water, with
    a following and with a head current of 0.1 m/s along the transit; NLP at N = 80
    from the two cold starts that converge in all three (nlp.starts; the line and
    tilt+++ ran to their caps or to worse optima: 28 of the starts' 39 s) and
    STPP_2 from it.
    """
    along = np.array([5.0, 3.0, 0.0]) / np.hypot(5.0, 3.0)
    out = {}
    for name, vc in (("still", 0 * along), ("following", 0.1 * along),
                     ("head", -0.1 * along)):
        mission = _mission(vc, nlp={"nodes": 80, "starts": ["tilt+-+", "tilt++0"]},
                           stpp={"starts": 2})
        nlp = solve_nlp(mission)
        plan = solve_stpp(mission, with_overrides(mission.stpp, switches=2), nlp=nlp)
        out[name] = (mission, nlp, plan)
    return out


def test_a_following_current_shortens_the_transit_and_a_head_current_lengthens_it(transits):
    T = {k: (nlp.final_time, plan.final_time) for k, (_, nlp, plan) in transits.items()}
    assert all(nlp.converged and plan.converged for _, nlp, plan in transits.values())
    for method in (0, 1):   # the NLP and STPP_2 see the current alike
        assert T["following"][method] < T["still"][method] < T["head"][method]
    for nlp_T, stpp_T in T.values():   # the NLP bounds the flyable plan
        assert nlp_T <= stpp_T * (1 + 1e-3)
    # the two methods agree on the current's effect to within a few percent of it
    for k in ("following", "head"):
        d_nlp, d_stpp = T[k][0] - T["still"][0], T[k][1] - T["still"][1]
        assert d_nlp * d_stpp > 0 and abs(d_nlp - d_stpp) < 0.5 * abs(d_nlp)


def test_plans_in_a_current_re_fly_in_that_current(transits, tmp_path):
    """verify re-flies the stored plan in the mission's current (within 1e-6); the same
    thrusts flown in still water miss the target by about the current's drift.
    """
    mission, _, plan = transits["following"]
    assert verify(plan).terminal_error < 1e-6
    path = write_result(tmp_path / "p.h5", plan)
    back = read_result(path)
    assert np.array_equal(back.mission.current, mission.current)
    res = CliRunner().invoke(cli, ["verify", str(path)])
    assert res.exit_code == 0, res.output
    still = dataclasses.replace(plan, mission=dataclasses.replace(mission,
                                                                  current=np.zeros(3)))
    assert verify(still).position_error > 0.3
    with h5py.File(path) as fh:   # nu_r = nu - (R^T v_c, 0) beside the state
        state, rel = fh["trajectory/state"][()], fh["trajectory/relative_velocity"][()]
        np.testing.assert_array_equal(fh.attrs["current"], mission.current)
    R = np.array(rotation(*state[-1, 3:6]))
    np.testing.assert_allclose(rel[-1, :3], state[-1, 6:9] - R.T @ mission.current,
                               atol=1e-14)


def test_a_current_faster_than_the_vehicle_against_the_target_is_infeasible(tmp_path):
    """1.2 m/s against the target: faster than the paper vehicle swims in steady flight
    (about 1 m/s at full thrust, net buoyancy included): infeasible before any solve,
    with the numbers in one line, for both methods.
    """
    path = tmp_path / "hopeless.yaml"
    path.write_text("vehicle: paper-auv\nfinal_state: {x: 5, y: 3}\n"
                    "current: {x: -1.2}\n")
    mission = load_mission(path)
    nlp = solve_nlp(mission)
    assert nlp.status == "infeasible" and nlp.levels[0].ipopt_status == NOT_SOLVED
    assert "current (1.2 m/s) is faster than the vehicle" in nlp.diagnosis
    assert "upstream" in nlp.diagnosis
    plan = solve_stpp(mission)
    assert plan.status == "infeasible" and plan.diagnosis == nlp.diagnosis
    res = CliRunner().invoke(cli, ["stpp", str(path), "-p", "2", "-o",
                                   str(tmp_path / "s.h5")])
    assert res.exit_code == 3
    assert "infeasible" in res.stdout and len(res.stdout.strip().splitlines()) == 1
    # holding station at the end in a following current that fast: also hopeless
    path.write_text("vehicle: paper-auv\nfinal_state: {x: 5, y: 3}\ncurrent: {x: 1.2}\n")
    assert "holding its velocity over ground" in solve_nlp(load_mission(path)).diagnosis


def test_a_final_time_below_the_minimum_says_so():
    """Energy at a fixed T of 6 s, half the paper mission's minimum time: the NLP is
    infeasible and says by how much, in seconds.
    """
    text = ("vehicle: paper-auv\nfinal_state: {x: 5, y: 3}\nobjective: energy\n"
            "final_time: 6\n")
    res = solve_nlp(load_mission_text(text, "ft.yaml"))
    assert res.status == "infeasible"
    assert res.diagnosis.startswith("final_time 6 s: the minimum time of this mission is")
    T_min = float(res.diagnosis.rsplit(" is ", 1)[1].split()[0])
    assert T_min == pytest.approx(12.45, abs=0.05)   # the paper mission, docs/model.md


def test_the_current_is_a_declared_mission_key(tmp_path):
    mission = _mission([0.1, 0.0, -0.02])
    assert load_mission_text(mission.to_yaml()).current.tolist() == [0.1, 0.0, -0.02]
    path = tmp_path / "m.yaml"
    path.write_text("vehicle: paper-auv\nfinal_state: {x: 5}\ncurrent: {x: 0.1, u: 1}\n")
    res = CliRunner().invoke(cli, ["validate", str(path)])
    assert res.exit_code == 2
    assert res.stderr.strip() == f"auvplan: {path}:3: current.u: unknown key"
