"""Thrusters (vehicle key ``thrusters``, tau = B u; docs/model.md section 2): the
allocation against a hand computation, six axis-aligned thrusters against the body-force
vehicle in both methods, the 8-thruster example end to end, and a blind direction.
"""
import math

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS

from auvplan.analysis.verify import verify
from auvplan.cli import cli
from auvplan.config.loader import (
    PAPER_VEHICLE,
    Thruster,
    load_mission,
    load_mission_text,
    with_overrides,
)
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.stpp.method import solve_stpp
from auvplan.model.problem import Problem

AXES = ("X", "Y", "Z", "K", "M", "N")


def paper_with(thrusters) -> dict:
    vehicle = {k: v for k, v in PAPER_VEHICLE.items() if not k.startswith("thrust_")}
    vehicle["thrusters"] = thrusters
    return vehicle


def mission_text(vehicle: dict, final="{x: 5, y: 3}") -> str:
    return yaml.safe_dump({"name": "thrusters", "vehicle": vehicle}) + f"final_state: {final}\n"


def test_allocation_column_by_hand():
    """r x d of a propeller at r = (0.5, 0.3, 0.1) m pushing along (1, -1, 0):
    d = (1, -1, 0) / sqrt 2, r x d = (y d_z - z d_y, z d_x - x d_z, x d_y - y d_x)
    = (0.1, 0.1, -0.8) / sqrt 2.
    """
    t = Thruster(name="p", min=-10.0, max=10.0, position=(0.5, 0.3, 0.1), direction=(1.0,
    -1.0, 0.0))
    s = 1 / math.sqrt(2)
    np.testing.assert_allclose(t.column, [s, -s, 0, 0.1 * s, 0.1 * s, -0.8 * s],
                               rtol=0, atol=1e-15)
    np.testing.assert_array_equal(Thruster(name="k", min=-5, max=5, axis="K").column, np.eye(6)[3])


def test_example_vehicle_has_eight_thrusters_and_full_authority():
    mission = load_mission(CONFIGS / "octo_survey_limited.yaml")
    v = mission.vehicle
    assert len(v.thrusters) == 8 and v.allocation.shape == (6, 8)
    assert np.linalg.matrix_rank(v.allocation) == 6
    lo, hi = Problem.from_mission(mission).body_thrust_range
    assert np.all(lo < 0) and np.all(hi > 0)
    # the round trip through the stored mission keeps the vehicle exactly
    assert load_mission_text(mission.to_yaml()).vehicle == v


@pytest.fixture(scope="module")
def aligned():
    """The paper vehicle, and the same with six idealised thrusters on the body axes
    carrying the paper's ranges (u = tau).
    """
    lo, hi = PAPER_VEHICLE["thrust_min"], PAPER_VEHICLE["thrust_max"]
    thrusters = [{"name": f"t{a}", "axis": a, "min": lo[j], "max": hi[j]}
                 for j, a in enumerate(AXES)]
    body = load_mission()
    six = load_mission_text(mission_text(paper_with(thrusters)))
    np.testing.assert_array_equal(six.vehicle.allocation, np.eye(6))
    return body, six


def test_aligned_thrusters_give_the_body_force_results(aligned):
    body, six = aligned
    results = []
    for m in (body, six):
        nlp = solve_nlp(m, with_overrides(m.nlp, refine=(100, 200)))
        assert nlp.converged
        plan = solve_stpp(m, with_overrides(m.stpp, switches=2, starts=2), nlp=nlp)
        assert plan.converged
        results.append((nlp, plan))
    (n1, p1), (n2, p2) = results
    assert n2.final_time == pytest.approx(n1.final_time, abs=1e-7)
    assert p2.final_time == pytest.approx(p1.final_time, abs=1e-7)
    assert set(n2.structure) == {f"t{a}" for a in AXES}


def test_eight_thrusters_end_to_end(tmp_path):
    """NLP -> STPP -> HDF5 -> verify, plot, check on thruster controls."""
    mission = load_mission(CONFIGS / "octo_survey_limited.yaml")
    nlp = solve_nlp(mission, with_overrides(mission.nlp, refine=(170, 340)))
    assert nlp.converged and nlp.control.shape == (340, 8)
    assert nlp.state[:, 2].min() >= 0.5 - 1e-9                 # the depth limit
    plan = solve_stpp(mission, with_overrides(mission.stpp, switches=3, starts=2), nlp=nlp)
    assert plan.converged and plan.thrusts.shape == (4, 8)
    assert nlp.final_time <= plan.final_time
    check = verify(plan)
    assert check.terminal_error <= 1e-6 and check.state_violation <= 1e-3
    from auvplan.outputs.hdf5 import write_result

    path = write_result(tmp_path / "octo.h5", plan)
    runner = CliRunner()
    for args in (["verify", str(path)], ["check", str(path)],
                 ["plot", str(path), "-o", str(tmp_path / "octo.png")], ["show", str(path)]):
        res = runner.invoke(cli, args)
        assert res.exit_code == 0, (args, res.output)
    import h5py

    with h5py.File(path) as fh:
        names = [n.decode() for n in fh["trajectory/thrust_component"][()]]
    assert names == [t.name for t in mission.vehicle.thrusters]


def test_blind_direction_named_before_any_solve(tmp_path):
    """Four horizontal thrusters give no heave force and no roll or pitch moment: a dive
    is infeasible, said in one line before any solve; a level transit is accepted.
    """
    thrusters = [{"name": f"h{k}", "position": [sx * 0.5, sy * 0.3, 0.0],
                  "direction": [1, -sx * sy, 0], "min": -10, "max": 15}
                 for k, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)])]
    path = tmp_path / "dive.yaml"
    path.write_text(mission_text(paper_with(thrusters), "{x: 5, z: 3}"))
    res = CliRunner().invoke(cli, ["nlp", str(path), "-o", str(tmp_path / "dive.h5")])
    assert res.exit_code == 3, res.output
    lines = [line for line in res.stderr.splitlines() if "infeasible" in line]
    assert lines and "no Z force and no K or M moment" in lines[0]
    assert "depth by 3 m" in lines[0]
    level = load_mission_text(mission_text(paper_with(thrusters), "{x: 5}"))
    from auvplan.model.reach import unreachable

    assert unreachable(Problem.from_mission(level)) == ""
