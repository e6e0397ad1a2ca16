"""State limits (mission key ``state_bounds``, docs/methods.md "State limits"): a
mission whose unconstrained optimum breaks a limit, solved with the limit by both
methods; the path samples' exact derivatives; verify's dense check.
"""
import json

import numpy as np
import pytest
from click.testing import CliRunner

from auvplan.analysis.verify import STATE_TOLERANCE, verify
from auvplan.cli import cli
from auvplan.config.loader import load_mission_text, with_overrides
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.stpp.method import auv_system, solve_stpp
from auvplan.methods.stpp.shooting import PathSamples, Shooting, Tolerances
from auvplan.model.problem import Problem
from auvplan.outputs.hdf5 import write_result

#: The paper's mission; its time-optimal surge speed peaks above 0.4 m/s (measured
#: 0.475 m/s at N = 200), so a limit of 0.4 m/s binds.
MISSION = """
name: surge-limit
vehicle: paper-auv
final_state: {x: 5, y: 3}
"""
LIMIT = 0.4
U = 6  # index of the surge speed u in chi


@pytest.fixture(scope="module")
def pair():
    free = load_mission_text(MISSION)
    limited = load_mission_text(MISSION + f"state_bounds: {{u: [null, {LIMIT}]}}\n")
    settings = with_overrides(free.nlp, refine=(100, 200))
    return (free, solve_nlp(free, settings)), (limited, solve_nlp(limited, settings))


def test_the_unconstrained_optimum_breaks_the_limit(pair):
    (_, free), _ = pair
    assert free.converged
    assert free.state[:, U].max() > LIMIT + 0.05


def test_nlp_obeys_the_limit_at_every_node_and_is_slower(pair):
    (_, free), (mission, limited) = pair
    assert limited.converged
    assert limited.state[:, U].max() <= LIMIT + 1e-8
    assert limited.final_time > free.final_time * (1 + 1e-3)
    check = verify(limited)
    assert check.state_violation <= STATE_TOLERANCE["nlp"]
    problem = Problem.from_mission(mission)
    np.testing.assert_array_equal(problem.state_limited, [U])


def test_stpp_obeys_the_limit_on_the_dense_reflight(pair):
    (free_mission, free), (mission, limited) = pair
    plan = solve_stpp(mission, with_overrides(mission.stpp, switches=3), nlp=limited)
    assert plan.converged, plan.message
    check = verify(plan)
    assert check.state_violation <= STATE_TOLERANCE["stpp"]
    assert plan.state_violation == pytest.approx(check.state_violation, abs=1e-4)
    assert plan.state[:, U].max() <= LIMIT + STATE_TOLERANCE["stpp"]
    unlimited = solve_stpp(free_mission, with_overrides(free_mission.stpp, switches=3),
                           nlp=free)
    assert unlimited.converged
    assert unlimited.state[:, U].max() > LIMIT + 0.05       # the limit binds for STPP too
    assert plan.final_time > unlimited.final_time


@pytest.mark.parametrize("ramp", [0.0, 0.4])
def test_path_sample_jacobian_matches_finite_differences(ramp):
    """Dymos' check_partials: the path rows of the shooting Jacobian (dense output of
    the sensitivities, on the arcs and on the ramps) against central differences.
    """
    problem = Problem.from_mission(load_mission_text(MISSION))
    path = PathSamples(np.array([2, 4, U]), 5)
    sh = Shooting(auv_system(problem), problem.chi0, switches=2, ramp=ramp,
                  tol=Tolerances(1e-13, 1e-14), path=path)
    rng = np.random.default_rng(4)
    z = sh.join([2.0, 3.0, 1.5], rng.uniform(problem.tau_min, problem.tau_max, (3, 6)))
    value = sh.evaluate(z)
    pieces = 3 + (2 if ramp else 0)
    assert value.path.shape == (sh.n_path,) == (pieces * 5 * 3,)
    J_fd = np.empty_like(value.path_jacobian)
    for j in range(sh.nz):
        dz = np.zeros(sh.nz)
        dz[j] = 1e-6 * max(1.0, abs(z[j]))
        J_fd[:, j] = (sh.evaluate(z + dz).path - sh.evaluate(z - dz).path) / (2 * dz[j])
    scale = np.abs(J_fd).max()
    np.testing.assert_allclose(value.path_jacobian, J_fd, rtol=0, atol=1e-6 * scale)
    # the samples are the states of an independent re-flight at the same times
    t, x, _ = sh.simulate(z, points_per_segment=6)
    arc0 = x[1:6]            # s_m = m / 6, m = 1..5 of the first arc
    np.testing.assert_allclose(value.path[:15].reshape(5, 3), arc0[:, [2, 4, U]],
                               atol=1e-9)


def test_verify_fails_a_plan_that_breaks_the_limit(pair, tmp_path):
    """The unconstrained plan, re-read as a plan of the limited mission, breaks the
    limit: verify says so and exits 3; the limited one passes.
    """
    (_, free), (mission, limited) = pair
    import dataclasses

    breaking = dataclasses.replace(free, mission=mission)
    bad = write_result(tmp_path / "bad.h5", breaking)
    good = write_result(tmp_path / "good.h5", limited)
    runner = CliRunner()
    res = runner.invoke(cli, ["verify", str(bad), "--json"])
    assert res.exit_code == 3, res.output
    payload = json.loads(res.stdout)
    assert payload["state_violation_component"] == "u"
    assert payload["state_violation"] > 0.05 and not payload["ok"]
    res = runner.invoke(cli, ["verify", str(good)])
    assert res.exit_code == 0, res.output
