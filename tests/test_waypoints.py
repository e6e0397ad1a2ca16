"""Missions through waypoints: one plan over legs (docs/methods.md, "Waypoints").

The references are the project's own single-leg missions: a waypoint given as a full
state at rest splits a mission into two that the NLP solves separately, so the legs'
times must add up (to the discretisation error the automatic grids accept); freeing
the velocity there, then accepting a pass within a distance, can only shorten it.
"""
import json

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from auvplan.analysis.verify import verify
from auvplan.cli import cli
from auvplan.config.loader import load_mission, load_mission_text
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.stpp.method import solve_stpp
from auvplan.model.problem import Problem
from auvplan.numerics.flight import fly_legs
from auvplan.outputs.hdf5 import read_result, write_nlp, write_stpp
from auvplan.outputs.plots import plot_route

LEG_A = "vehicle: paper-auv\nfinal_state: {x: 3}\n"
LEG_B = "vehicle: paper-auv\ninitial_state: {x: 3}\nfinal_state: {x: 3, y: 3}\n"
THROUGH = "vehicle: paper-auv\nfinal_state: {{x: 3, y: 3}}\nwaypoints:\n  - {wp}\n"
AT_REST = "{x: 3, y: 0, z: 0, phi: 0, theta: 0, psi: 0, u: 0, v: 0, w: 0, p: 0, q: 0, r: 0}"


def mission(text):
    return load_mission_text(text, "waypoints.yaml")


@pytest.fixture(scope="module")
def solved():
    """NLPs (automatic grids) of the two single legs and of the mission through the
    waypoint at rest, passed at any velocity, and passed within 0.5 m.
    """
    out = {"A": solve_nlp(mission(LEG_A)), "B": solve_nlp(mission(LEG_B))}
    for name, wp in (("rest", AT_REST), ("free", "{x: 3, y: 0, z: 0}"),
                     ("within", "{x: 3, y: 0, z: 0, within: 0.5}")):
        out[name] = solve_nlp(mission(THROUGH.format(wp=wp)))
    assert all(r.converged for r in out.values()), {k: r.status for k, r in out.items()}
    return out


def test_a_waypoint_at_rest_gives_the_sum_of_the_two_missions(solved):
    rest, a, b = solved["rest"], solved["A"], solved["B"]
    # each T is within its grid's accepted relative error (accuracy 1e-3, Richardson
    # estimate of the last level) of the continuous optimum: so are the sums
    slack = sum(r.final_time * max(r.levels[-1].time_error, 1e-6) for r in (a, b, rest))
    assert rest.final_time == pytest.approx(a.final_time + b.final_time, abs=3 * slack)
    assert [leg.duration for leg in rest.legs] == pytest.approx(
        [a.final_time, b.final_time], abs=3 * slack)
    assert abs(rest.final_time - a.final_time - b.final_time) < 2e-3 * rest.final_time


def test_passing_at_speed_is_faster_than_stopping_and_within_faster_still(solved):
    rest, free, within = (solved[k].final_time for k in ("rest", "free", "within"))
    assert free < 0.9 * rest           # measured: 20.4 % faster
    assert within < 0.97 * free        # measured: 7.9 % faster
    # the plans pass as asked: the re-flown state at the junction
    for name, r in (("free", 0.0), ("within", 0.5)):
        res = solved[name]
        problem = Problem.from_mission(res.mission)
        states = fly_legs(problem.model, res.segments(), problem.chi0, res.segment_leg_ends())
        dist = np.linalg.norm(states[0][:3] - [3.0, 0.0, 0.0])
        assert dist <= r + 5e-3
        assert np.linalg.norm(states[0][6:9]) > 0.2   # it does not stop there
    assert np.linalg.norm(solved["within"].legs[0].miss) < 5e-3


def test_legs_and_junction_are_continuous(solved):
    res = solved["free"]
    legs = res.legs
    assert len(legs) == 2 and legs[0].start == 0.0
    assert legs[1].start == pytest.approx(legs[0].duration, rel=1e-12)
    assert sum(leg.duration for leg in legs) == pytest.approx(res.final_time, rel=1e-12)
    k = legs[0].nodes   # the junction node is shared: one state, one time
    assert res.time[k] == pytest.approx(legs[0].duration, rel=1e-12)
    assert res.state[k, :3] == pytest.approx([3.0, 0.0, 0.0], abs=1e-9)
    # each leg's own grid: steps of T_l / N_l
    h = np.diff(res.time)
    assert h[:k] == pytest.approx(legs[0].duration / legs[0].nodes, rel=1e-9)
    assert h[k:] == pytest.approx(legs[1].duration / legs[1].nodes, rel=1e-9)


@pytest.fixture(scope="module")
def stpp_free(solved):
    return solve_stpp(solved["free"].mission, nlp=solved["free"])


def test_stpp_over_legs_meets_the_waypoint(solved, stpp_free, tmp_path_factory):
    s, nlp = stpp_free, solved["free"]
    assert s.converged, s.message
    assert s.switches == 3 and [leg.switches for leg in s.legs] == [3, 3]
    assert len(s.durations) == 8
    assert nlp.final_time <= s.final_time * (1 + 1e-3)
    v = verify(s)   # an independent re-flight: the waypoint and the final state
    assert v.terminal_error < 1e-6
    assert v.waypoint_miss.shape == (1,) and v.waypoint_miss[0] < 1e-6
    assert s.legs[0].miss == pytest.approx(v.waypoint_miss[0], abs=1e-8)
    # the file keeps the legs and the per-leg counts
    path = tmp_path_factory.mktemp("legs") / "s.h5"
    write_stpp(path, s)
    back = read_result(path)
    assert [(leg.start, leg.duration, leg.switches) for leg in back.legs] == [
        (leg.start, leg.duration, leg.switches) for leg in s.legs]
    with h5py.File(path) as fh:
        assert fh["legs"].shape == (2,)


def test_per_leg_switch_counts(solved):
    nlp = solved["within"]
    s = solve_stpp(nlp.mission, nlp.mission.stpp.model_copy(
        update={"leg_switches": (1, 2)}), nlp=nlp)
    assert s.converged, s.message
    assert s.switches == (1, 2) and len(s.durations) == 5
    assert [leg.switches for leg in s.legs] == [1, 2]
    v = verify(s)
    assert v.terminal_error < 1e-6 and v.waypoint_miss[0] < 1e-6
    assert "p = 1,2" in s.message


def test_cli_show_verify_plot_export_of_legs(solved, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_nlp("w.h5", solved["within"])
    runner = CliRunner()
    shown = runner.invoke(cli, ["show", "w.h5", "--json"])
    legs = json.loads(shown.output)["legs"]
    assert [leg["nodes"] for leg in legs] == [leg.nodes for leg in solved["within"].legs]
    text = runner.invoke(cli, ["show", "w.h5"]).output
    assert "leg  start (s)  duration (s)" in text
    res = runner.invoke(cli, ["verify", "w.h5", "--json"])
    assert res.exit_code == 0, res.output
    assert len(json.loads(res.output)["waypoint_miss"]) == 1
    res = runner.invoke(cli, ["plot", "w.h5", "-o", "w.png"])
    assert res.exit_code == 0 and (tmp_path / "w-route.png").exists()
    res = runner.invoke(cli, ["export", "w.h5", "--rate", "20", "-o", "w.csv"])
    assert res.exit_code == 0, res.output
    rows = (tmp_path / "w.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) <= solved["within"].final_time


def test_route_figure_draws_the_path_and_the_waypoints(solved):
    res = solved["within"]
    fig = plot_route([res], None)
    plan, depth = fig.axes
    path = plan.lines[0]
    np.testing.assert_array_equal(path.get_xdata(), res.state[:, 1])   # east across
    np.testing.assert_array_equal(path.get_ydata(), res.state[:, 0])   # north up
    marks = [ln for ln in plan.lines if ln.get_marker() == "D"]
    assert [(m.get_xdata()[0], m.get_ydata()[0]) for m in marks] == [(0.0, 3.0)]
    circles = plan.patches
    assert len(circles) == 1 and circles[0].radius == 0.5
    np.testing.assert_array_equal(depth.lines[0].get_ydata(), res.state[:, 2])
    assert depth.yaxis_inverted()


@pytest.mark.slow
def test_lawnmower_on_the_octo_vehicle_by_the_default_command(tmp_path, monkeypatch):
    """The six-waypoint survey of configs/survey_lawnmower.yaml, as `auvplan nlp` runs
    it (one of the longest tests; its time: docs/performance.md).
    """
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(cli, ["nlp", str(CONFIGS / "survey_lawnmower.yaml"), "-q",
                                   "-o", "lawn.h5"])
    assert res.exit_code == 0, res.output
    plan = read_result("lawn.h5")
    assert len(plan.legs) == 7
    v = verify(plan)
    assert v.error < 1e-2
    m = load_mission(CONFIGS / "survey_lawnmower.yaml")
    # every waypoint passed: the stored grid state at each junction is the waypoint
    ends = np.cumsum([leg.nodes for leg in plan.legs])[:-1]
    for w, k in zip(m.waypoints, ends):
        assert plan.state[k, :3] == pytest.approx(w.state[:3], abs=1e-8)
    # the plan trades the stops away: faster than the legs flown one by one
    stop_and_go = plan.levels[0].starts[0]
    assert stop_and_go.name == "stop-and-go"
    assert plan.final_time < 0.99 * stop_and_go.initial_time


def test_flights_report_the_waypoint_miss(stpp_free):
    """Flown on the model itself the plan meets its waypoint; on vehicles 20 % off,
    open loop, it does not (auvplan fly's ``waypoint`` column).
    """
    from auvplan.analysis.montecarlo import Perturbation, fly

    exact, = fly([stpp_free], 2, Perturbation(spread=0.0), controller="none")
    assert exact.open_loop["waypoint"]["p99"] < 1e-5
    off, = fly([stpp_free], 8, Perturbation(spread=0.2), controller="none")
    assert off.open_loop["waypoint"]["median"] > 1e-2


def test_legs_carry_the_lag_and_the_limits():
    """A lagged, depth-limited vehicle through a waypoint passed at a given surge
    speed: both methods plan it, the lagged thrust is continuous at the junction (one
    state), and the re-flights (lag included) meet the waypoint and the final state.
    (A current enters the legs through the same model; its first NLP compiles a kernel
    for a minute, so it is left to the single-leg tests of tests/test_current.py.)
    """
    import yaml

    from auvplan.config.loader import PAPER_VEHICLE

    vehicle = dict(PAPER_VEHICLE, time_constant=0.2)
    m = load_mission_text(yaml.safe_dump({
        "vehicle": vehicle, "final_state": {"x": 4, "y": 2, "z": 1},
        "waypoints": [{"x": 2, "z": 0.5, "u": 0.4}],
        "state_bounds": {"z": [-0.2, 1.2]},
        "stpp": {"switches": 2, "starts": 2}}), "lagged.yaml")
    nlp = solve_nlp(m)
    assert nlp.converged, nlp.message
    k = nlp.legs[0].nodes
    assert nlp.state.shape[1] == 18   # (eta, nu, u): the lag's thrust is a state
    assert nlp.state[k, [0, 2, 6]] == pytest.approx([2.0, 0.5, 0.4], abs=1e-9)
    v = verify(nlp)
    assert v.error < 1e-2 and v.state_violation < 1e-2
    s = solve_stpp(m, nlp=nlp)
    assert s.converged, s.message
    v = verify(s)
    assert v.terminal_error < 1e-6 and v.waypoint_miss[0] < 1e-6
    assert v.state_violation < 1e-3
    assert nlp.final_time <= s.final_time * (1 + 1e-3)


def test_nlp_from_a_plan_over_legs_tries_the_feasible_starts(stpp_free):
    """`auvplan nlp --from PLAN` of a mission with waypoints: the plan and the
    stop-and-go start (both meet the waypoints), the line and tilted ones only if
    neither converges; the plan's legs size the grid.
    """
    res = solve_nlp(stpp_free.mission, plan=stpp_free)
    assert res.converged
    assert [s.name for s in res.levels[0].starts] == ["plan", "stop-and-go"]
    assert res.final_time <= stpp_free.final_time
