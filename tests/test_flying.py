"""Flying a plan (docs/methods.md, "Tracking" and "Flying the plan"): the LQR that holds
it, the paired Monte-Carlo flights open and closed loop, the reserve, the schedule.
"""
import csv
import json

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from auvplan.analysis.montecarlo import Perturbation, fly
from auvplan.analysis.tracking import lqr, weights
from auvplan.analysis.verify import verify
from auvplan.cli import cli
from auvplan.config.loader import load_mission, load_mission_text, with_overrides
from auvplan.methods.stpp.method import solve_stpp
from auvplan.model.problem import Problem
from auvplan.numerics.flight import fly_segments
from auvplan.outputs.hdf5 import read_result, read_tracking, write_result


@pytest.fixture(scope="module")
def plan(paper_nlp100):
    """The paper mission's STPP_2 from its N = 100 NLP."""
    mission, nlp = paper_nlp100
    return solve_stpp(mission, with_overrides(mission.stpp, switches=2, starts=2), nlp=nlp)


@pytest.fixture(scope="module")
def tracker(plan):
    return lqr(plan)


def test_the_gains_solve_the_riccati_equation_at_the_end(plan, tracker):
    """K(T) = R^-1 B(T)^T Q_f (the terminal condition), K of shape (n_u, 12), and the
    reference is the plan re-flown (its end within 1e-8 of the target).
    """
    problem = Problem.from_mission(plan.mission)
    Q, R, Qf = weights(problem, plan.mission.tracking)
    import casadi as ca

    F = problem.model.casadi_rhs()
    x, u = ca.SX.sym("x", 12), ca.SX.sym("u", 6)
    B = np.array(ca.Function("B", [x, u], [ca.jacobian(F(x, u, problem.model.parameters), u)])(
        tracker.state[-1], tracker.control[-1]))
    np.testing.assert_allclose(tracker.gains[-1], np.linalg.solve(R, B.T @ Qf), rtol=1e-9,
                               atol=1e-9 * np.abs(tracker.gains[-1]).max())
    assert tracker.gains.shape == (len(tracker.time), 6, 12)
    np.testing.assert_allclose(tracker.state[-1], problem.chiT, atol=1e-8)


def test_zero_spread_flies_the_plan_open_and_closed_loop(plan):
    """On vehicles equal to the model both modes meet the target, and the feedback
    never saturates. Open loop to the flights' tolerance (rtol 1e-7: measured 1.6e-8
    m); closed loop to 1e-5 m: the feedback's large gains act on the difference
    between the flight and the reference interpolated between its 2000 grid points
    (cubic Hermite; measured 7.6e-7 m).
    """
    rows = fly([plan], 3, Perturbation(spread=0.0, seed=1))
    nominal = verify(plan).position_error
    raw = rows[0].raw
    np.testing.assert_allclose(raw["open_loop"]["position"], nominal, atol=1e-6)
    assert np.all(raw["closed_loop"]["position"] < 1e-5)
    assert np.all(raw["closed_loop"]["saturation"] == 0.0)


def test_the_feedback_holds_the_plan_on_uncertain_vehicles(plan):
    """Spread 0.2 on damping, added mass and inertia and 0.05 m/s of unknown current:
    the closed loop misses by far less than the open loop (median), paired samples.
    """
    rows = fly([plan], 16, Perturbation(spread=0.2, current_spread=0.05, seed=3))
    ol, cl = rows[0].open_loop["position"], rows[0].closed_loop["position"]
    assert cl["median"] < ol["median"] / 5
    assert ol["median"] > 0.1


def test_seeds_reproduce_and_jobs_do_not_change_the_flights(plan):
    how = Perturbation(spread=0.2, seed=5)
    a = fly([plan], 8, how, controller="none")[0].raw["open_loop"]["position"]
    b = fly([plan], 8, how, controller="none", jobs=2)[0].raw["open_loop"]["position"]
    c = fly([plan], 8, Perturbation(spread=0.2, seed=6),
            controller="none")[0].raw["open_loop"]["position"]
    np.testing.assert_allclose(a, b, rtol=1e-5)   # batches of other sizes: other steps
    assert not np.allclose(a, c)
    again = fly([plan], 8, how, controller="none")[0].raw["open_loop"]["position"]
    np.testing.assert_array_equal(a, again)


def test_track_stores_the_gains_and_fly_reports_both_modes(plan, tracker, tmp_path):
    path = write_result(tmp_path / "p.h5", plan)
    res = CliRunner().invoke(cli, ["track", str(path)])
    assert res.exit_code == 0, res.output
    stored = read_tracking(path)
    np.testing.assert_array_equal(stored.gains, tracker.gains)
    assert read_result(path).converged                       # the file is still whole
    res = CliRunner().invoke(cli, ["fly", str(path), "--samples", "6", "--json", "-o",
                                   str(tmp_path / "f.png")])
    assert res.exit_code == 0, res.output
    row = json.loads(res.stdout)
    for mode in ("open_loop", "closed_loop"):
        for what in ("position", "attitude"):
            assert set(row[mode][what]) == {"median", "p90", "p99"}
    assert row["closed_loop"]["position"]["median"] < row["open_loop"]["position"]["median"]
    assert (tmp_path / "f.png").exists()
    res = CliRunner().invoke(cli, ["fly", str(path), "--samples", "4", "--json",
                                   "--controller", "none"])
    assert res.exit_code == 0 and json.loads(res.stdout)["closed_loop"] is None


def test_the_flight_figure_draws_the_flown_paths(plan):
    from auvplan.outputs.plots import plot_flights as plot

    rows = fly([plan], 4, Perturbation(spread=0.1, seed=2))
    fig = plot(rows, None, Perturbation(spread=0.1))
    paths = rows[0].raw["closed_loop"]["paths"]
    lines = fig.axes[0].get_lines()
    assert len(lines) == 4 + 1          # the flown paths, then the plan's
    np.testing.assert_array_equal(lines[-1].get_xdata(), plan.state[:, 1])
    np.testing.assert_array_equal(lines[-1].get_ydata(), plan.state[:, 0])
    for k, line in enumerate(lines[:-1]):   # plan view: y east across, x north up
        np.testing.assert_array_equal(line.get_xdata(), paths[:, 1, k])
        np.testing.assert_array_equal(line.get_ydata(), paths[:, 0, k])


def test_a_thrust_reserve_plans_within_narrower_bounds():
    text = "vehicle: paper-auv\nfinal_state: {x: 5, y: 3}\nthrust_reserve: 0.2\n"
    mission = load_mission_text(text, "r.yaml")
    problem = Problem.from_mission(mission)
    v = mission.vehicle
    np.testing.assert_allclose(problem.tau_max - problem.tau_min,
                               0.8 * (v.thrust_max - v.thrust_min))
    np.testing.assert_allclose(problem.tau_max + problem.tau_min, v.thrust_max + v.thrust_min)


def test_the_exported_schedule_re_flies_to_the_plan(plan, tmp_path):
    """The schedule held from row to row (zero-order hold) at 50 Hz and 200 Hz ends
    near the plan's final state, closer at the higher rate (the hold's error falls with
    the period).
    """
    path = write_result(tmp_path / "p.h5", plan)
    problem = Problem.from_mission(plan.mission)
    misses = []
    for rate in (50, 200):
        out = tmp_path / f"s{rate}.csv"
        res = CliRunner().invoke(cli, ["export", str(path), "--rate", str(rate), "-o",
                                       str(out)])
        assert res.exit_code == 0, res.output
        with open(out) as fh:
            rows = list(csv.DictReader(fh))
        assert list(rows[0])[:7] == ["t", "X", "Y", "Z", "K", "M", "N"]
        t = np.array([float(r["t"]) for r in rows])
        u = np.array([[float(r[c]) for c in "XYZKMN"] for r in rows])
        np.testing.assert_allclose(np.diff(t), 1.0 / rate, rtol=1e-6)
        durations = np.diff(np.append(t, plan.final_time))
        xf = fly_segments(problem.model.rhs_array, list(zip(durations, u, u)),
                          problem.chi0, 1e-10, 1e-12)
        misses.append(float(np.linalg.norm(xf[:3] - problem.chiT[:3])))
    assert misses[1] < misses[0] and misses[1] < 5e-3
    res = CliRunner().invoke(cli, ["track", str(path)])
    res = CliRunner().invoke(cli, ["export", str(path), "--rate", "10", "-o",
                                   str(tmp_path / "g.csv")])
    assert res.exit_code == 0 and (tmp_path / "g-gains.csv").exists()
    with open(tmp_path / "g-gains.csv") as fh:
        header = next(csv.reader(fh))
    assert header[0] == "t" and len(header) == 1 + 6 * 12 and header[1] == "K_X_x"


def test_fly_on_a_local_dask_cluster(plan):
    """The same flights on a Dask cluster (cloudpickled to its workers) as here."""
    distributed = pytest.importorskip("distributed")
    how = Perturbation(spread=0.2, seed=4)
    here = fly([plan], 4, how, controller="none")[0].raw["open_loop"]["position"]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        there = fly([plan], 4, how, controller="none",
                    scheduler=cluster.scheduler_address)[0].raw["open_loop"]["position"]
    np.testing.assert_array_equal(here, there)


@pytest.mark.parametrize("config", ["paper_mission.yaml", "paper_cross_current.yaml",
                                    "octo_survey_limited.yaml"])
def test_the_compiled_flight_is_the_numpy_flight(config):
    """The NLP's flight check flies its constant segments with SciPy's DOP853 method
    stepped in C on the CasADi evaluator (auvplan.numerics.flight.compiled_flight), everything
    else with solve_ivp on the numpy one: the same method and physics, so the two
    land within one tolerance unit of each other (rtol 1e-9, atol 1e-10 as the flight
    check uses them; measured 0.009 to 0.16 units). A ramp segment is flown by
    solve_ivp on both sides.
    """
    from auvplan.numerics.flight import fly_legs

    problem = Problem.from_mission(load_mission(CONFIGS / config))
    rng = np.random.default_rng(1)
    u = rng.uniform(problem.tau_min, problem.tau_max, size=(100, len(problem.tau_min)))
    segments = [(0.1, ui, ui) for ui in u]
    segments.insert(40, (0.3, u[39], u[40]))            # one ramp
    ends = [30, len(segments)]
    numpy_, compiled = (fly_legs(problem.model, segments, problem.chi0, ends, rtol=1e-9,
                                 atol=1e-10, compiled=c) for c in (False, True))
    scale = 1e-10 + 1e-9 * np.abs(numpy_)
    assert np.max(np.abs(compiled - numpy_) / scale) < 1
    assert np.max(np.abs(numpy_[-1] - problem.chi0)) > 0.1      # it went somewhere
