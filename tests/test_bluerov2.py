"""The BlueROV2 Heavy from published data (configs/bluerov2_heavy.yaml, docs/missions.md):
the file against the paper's own figures, then both methods, verify, track and fly on
it, on small grids.
"""
import json

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS

from auvplan.cli import cli
from auvplan.config.loader import load_mission, load_vehicle, with_overrides
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.stpp.method import solve_stpp
from auvplan.model.vehicle import VehicleModel
from auvplan.outputs.hdf5 import write_result


def test_full_forward_thrust_gives_the_papers_surge_speed():
    """The four horizontal thrusters at full forward thrust give X = 4 x 30.6 cos 45 deg
    (86.5 N) and no sway force or yaw moment; with the file's dampings the steady surge
    speed (X_u u + X_uu u^2 = X) is the 0.72 m/s that von Benzon et al. 2022, Table 4,
    report at 85 N (within 2 %, the table's rounding and the 1.5 N between 85 and
    86.5 N).
    """
    v = load_vehicle(CONFIGS / "bluerov2_heavy.yaml")
    u = np.array([30.6, 30.6, -30.6, -30.6, 0, 0, 0, 0])
    tau = v.allocation @ u
    assert tau[0] == pytest.approx(4 * 30.6 / np.sqrt(2), rel=1e-12)
    np.testing.assert_allclose(tau[[1, 2, 3, 5]], 0.0, atol=1e-12)
    a, b = -v.damping_linear[0], -v.damping_quadratic[0]
    speed = (-a + np.sqrt(a * a + 4 * b * 85.0)) / (2 * b)
    assert speed == pytest.approx(0.72, rel=0.02)
    model = VehicleModel(v)
    chi = np.zeros(12)
    chi[6] = speed
    drag = np.asarray(model.damping(list(chi[6:12])))   # D(nu) nu of docs/model.md s. 2
    assert drag[0] == pytest.approx(85.0, rel=1e-12)


def test_the_missions_load_with_their_limits():
    for name in ("bluerov2_transit.yaml", "bluerov2_lawnmower.yaml"):
        mission = load_mission(CONFIGS / name)
        assert mission.vehicle.name == "bluerov2-heavy"
        np.testing.assert_array_equal(np.asarray(mission.state_bounds)[3:5],
                                      [[-0.3, 0.3], [-0.3, 0.3]])
    assert len(load_mission(CONFIGS / "bluerov2_lawnmower.yaml").waypoints) == 2


@pytest.fixture(scope="module")
def short_turn(tmp_path_factory):
    """The BlueROV2 Heavy 3 m ahead at 2 m depth ending on a quarter turn, roll and pitch
    within 0.3 rad (configs/bluerov2_transit.yaml over a shorter distance): the NLP on
    N = 240 (the coarsest grid whose re-flown control `auvplan verify` accepts) and
    STPP_2 from it, written to files.
    """
    folder = tmp_path_factory.mktemp("bluerov2")
    mission = yaml.safe_load((CONFIGS / "bluerov2_transit.yaml").read_text())
    mission["vehicle"] = str(CONFIGS / "bluerov2_heavy.yaml")
    mission["final_state"]["x"] = 3
    path = folder / "turn.yaml"
    path.write_text(yaml.safe_dump(mission))
    m = load_mission(path)
    nlp = solve_nlp(m, with_overrides(m.nlp, refine=(240,)))
    stpp = solve_stpp(m, with_overrides(m.stpp, switches=2), nlp=nlp)
    files = folder / "nlp.h5", folder / "stpp.h5"
    for f, r in zip(files, (nlp, stpp)):
        write_result(f, r)
    return nlp, stpp, files


def test_both_methods_plan_it(short_turn):
    """The NLP converges within its limits, STPP_2 converges a few percent above it
    and reaches the target (terminal error 1e-6).
    """
    nlp, stpp, _ = short_turn
    assert nlp.converged and stpp.converged
    assert np.abs(nlp.state[:, 3:5]).max() <= 0.3 + 1e-6
    assert nlp.final_time < stpp.final_time < 1.25 * nlp.final_time
    assert stpp.terminal_error < 1e-6


@pytest.mark.slow
def test_verify_track_and_fly_it(short_turn):
    """`auvplan verify` re-flies both plans within their tolerances (the NLP's 0.01,
    STPP's 1e-6); `auvplan track` stores the
    LQR's gains; `auvplan fly` flies 6 sampled vehicles (spread 0.1) with the feedback
    closer to the target than without it.
    """
    _, _, (nlp_file, stpp_file) = short_turn
    runner = CliRunner()
    for f, tolerance in ((nlp_file, "0.01"), (stpp_file, "1e-06")):
        res = runner.invoke(cli, ["verify", str(f)])
        assert res.exit_code == 0, res.output
        assert f"): within {tolerance}" in res.output
    res = runner.invoke(cli, ["track", str(stpp_file), "--json"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(cli, ["fly", str(stpp_file), "--samples", "6", "--spread", "0.1",
                              "--json"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.output.strip().splitlines()[-1])
    closed, open_ = report["closed_loop"]["position"], report["open_loop"]["position"]
    assert closed["median"] < open_["median"]
