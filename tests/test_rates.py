"""Rate-limited thrusters (vehicle key rate_limit; docs/methods.md, "Thruster rate
limits"): the NLP bounds every step of the command, STPP ramps at least the change over
the rate, both from the mission's initial thrust.
"""
import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from auvplan.analysis.verify import verify
from auvplan.cli import cli
from auvplan.config.loader import PAPER_VEHICLE, load_mission_text, with_overrides
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.stpp.method import auv_system, solve_stpp
from auvplan.methods.stpp.shooting import PathSamples, Shooting, Tolerances
from auvplan.model.problem import Problem

RATE = [10.0, 10.0, 20.0, 5.0, 5.0, 5.0]   # N/s and N m/s
#: N = 100, from the two cold starts that converge with and without the rate limit
#: (nlp.starts; the whole search is test_suite.py's): the line of the limited mission
#: and tilt+++ of the free one ran to their caps: 50 of the starts' 56 s
GRID = {"nodes": 100, "starts": ["tilt+-+", "tilt++0"]}


def _mission(rate=RATE, **keys):
    vehicle = dict(PAPER_VEHICLE)
    if rate is not None:
        vehicle["rate_limit"] = rate
    data = {"name": "rate", "vehicle": vehicle, "final_state": {"x": 5, "y": 3},
            "nlp": GRID, "stpp": {"starts": 2}, **keys}
    return load_mission_text(yaml.safe_dump(data), "rate.yaml")


@pytest.fixture(scope="module")
def nlps():
    free, limited = _mission(None), _mission()
    return (solve_nlp(free), solve_nlp(limited),
            solve_nlp(limited, with_overrides(limited.nlp, solver="casadi")))


def test_the_nlp_control_obeys_the_rate_on_every_interval(nlps):
    """|tau_k - tau_k-1| <= r h on every interval, the first from the initial thrust
    (zeros), to Ipopt's constraint tolerance; the casadi (NL file) backend, which reads
    the whole Pyomo model, solves the same problem to the same T; limits cost time.
    """
    free, limited, nl = nlps
    assert free.converged and limited.converged and nl.converged
    h = limited.final_time / limited.nodes
    steps = np.abs(np.diff(np.vstack([np.zeros(6), limited.control]), axis=0))
    assert np.all(steps <= np.array(RATE) * h * (1 + 1e-6) + 1e-7)
    assert np.any(steps >= np.array(RATE) * h * (1 - 1e-6))   # the limit binds
    assert limited.final_time > free.final_time
    assert nl.final_time == pytest.approx(limited.final_time, rel=1e-7)


def test_stpp_ramps_at_the_rate_and_re_flies(nlps):
    """STPP_2 from the limited NLP: every ramp (from the initial thrust, and at each
    junction) lasts at least the largest change over its rate; the plan flown through
    those ramps meets the target to 1e-9; the NLP bounds it.
    """
    mission = _mission()
    plan = solve_stpp(mission, with_overrides(mission.stpp, switches=2), nlp=nlps[1])
    assert plan.converged and plan.terminal_error < 1e-9
    assert verify(plan).terminal_error < 1e-9
    ends = np.vstack([mission.initial_thrust, plan.thrusts])
    need = np.max(np.abs(np.diff(ends, axis=0)) / np.array(RATE), axis=1)
    assert len(plan.ramps) == 3 and np.all(plan.ramps >= need * (1 - 1e-6) - 1e-9)
    assert plan.final_time == pytest.approx(plan.durations.sum() + plan.ramps.sum())
    assert nlps[1].final_time <= plan.final_time * (1 + 1e-3)


def test_the_shooting_jacobian_with_ramp_unknowns_is_exact():
    """check_partials: the Jacobian of the final state and of the path samples with
    respect to the durations, thrusts and ramp durations against central differences
    (relative error of the largest entries below 1e-5).
    """
    problem = Problem.from_mission(_mission())
    sh = Shooting(auv_system(problem), problem.chi0, 2, tol=Tolerances(1e-12, 1e-13),
                  path=PathSamples(np.array([2, 4]), 3), initial=problem.initial_thrust)
    rng = np.random.default_rng(8)
    z = sh.join([2.0, 1.5, 2.5], rng.uniform(-4, 4, size=(3, 6)), [0.6, 0.9, 0.4])
    value = sh.evaluate(z)
    J = np.vstack([value.jacobian, value.path_jacobian])
    fd = np.empty_like(J)
    for k in range(sh.nz):
        e = np.zeros(sh.nz)
        e[k] = 1e-6
        hi, lo = sh.evaluate(z + e), sh.evaluate(z - e)
        fd[:, k] = (np.concatenate([hi.final_state, hi.path])
                    - np.concatenate([lo.final_state, lo.path])) / 2e-6
    ramp_cols = slice(sh.nz - sh.n_ramps, sh.nz)
    for cols in (slice(0, sh.nz), ramp_cols):
        err = np.abs(J[:, cols] - fd[:, cols]).max() / np.abs(fd[:, cols]).max()
        assert err < 1e-5


def test_rate_limits_are_declared_keys(tmp_path):
    mission = _mission([4.0])
    np.testing.assert_array_equal(mission.vehicle.rate_limit, np.full(6, 4.0))
    assert load_mission_text(mission.to_yaml()) == mission
    path = tmp_path / "m.yaml"
    bad = dict(PAPER_VEHICLE, rate_limit=[1.0, 0.0])
    path.write_text(yaml.safe_dump({"vehicle": bad, "final_state": {"x": 1}}))
    res = CliRunner().invoke(cli, ["validate", str(path)])
    assert res.exit_code == 2 and "rate_limit.1: must be positive, not 0" in res.stderr
    path.write_text(yaml.safe_dump({"vehicle": dict(PAPER_VEHICLE, rate_limit=5.0),
                                    "final_state": {"x": 1}, "stpp": {"ramp": 0.5}}))
    res = CliRunner().invoke(cli, ["stpp", str(path), "-p", "1", "-q"])
    assert res.exit_code == 2 and "makes its own ramps" in res.stderr
