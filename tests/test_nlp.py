"""The NLP method: the Pyomo model, its NL/CasADi round trip, solves and refinement.

Reference values: docs/model.md section 5 (paper mission, Heun's scheme): T(N=100) =
12.4552 s, from two independent implementations.
"""
import json

import h5py
import numpy as np
import pyomo.environ as pe
import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from auvplan.cli import cli
from auvplan.config.loader import load_mission, with_overrides
from auvplan.methods.nlp import transcription as tr
from auvplan.methods.nlp.backends import IpoptExecutableBackend, get_backend
from auvplan.methods.nlp.method import solve_nlp, straight_line
from auvplan.model.problem import Problem

PAPER_T100 = 12.4552   # docs/model.md section 5
SURVEY = CONFIGS / "survey_dive_turn.yaml"


@pytest.fixture(scope="module")
def paper100(paper_nlp100):
    return paper_nlp100


@pytest.fixture(scope="module")
def survey():
    mission = load_mission(SURVEY)
    direct = solve_nlp(mission, with_overrides(mission.nlp, refine=(100,)))
    # the same NLP on the last level: without the smoothing term
    refined = solve_nlp(mission, with_overrides(mission.nlp, refine=(50, 100),
                                                smoothing=0.0))
    return mission, direct, refined


def random_point(problem, N, rng):
    T = rng.uniform(5, 15)
    chi = straight_line(problem, N) + rng.normal(scale=0.3, size=(N + 1, 12))
    chi[:, 3:6] = np.clip(chi[:, 3:6], -1.2, 1.2)
    chi[0], chi[-1] = problem.chi0, problem.chiT
    tau = rng.uniform(problem.tau_min, problem.tau_max, size=(N, 6))
    return T, chi, tau


def test_paper_mission_n100_default_initialisation(paper100):
    _, result = paper100
    assert result.status == "optimal"
    assert result.final_time == pytest.approx(PAPER_T100, abs=5e-4)


@pytest.mark.parametrize("mission_file", [SURVEY, CONFIGS / "paper_mission.yaml"])
def test_pyomo_constraints_match_numpy_heun_defects(mission_file):
    problem = Problem.from_mission(load_mission(mission_file))
    N = 20
    m = tr.build_model(problem, N)
    T, chi, tau = random_point(problem, N, np.random.default_rng(11))
    tr.initialise(m, T, chi, tau)
    pyomo_res = np.array([[pe.value(m.defect[k, i].body) for i in range(12)]
                          for k in range(N)])
    numpy_res = tr.heun_defects(problem, T, chi, tau)
    np.testing.assert_allclose(pyomo_res, numpy_res, rtol=0, atol=1e-10)
    assert np.abs(numpy_res).max() > 1e-2  # a point that is really not a solution


def test_nl_file_read_by_casadi_equals_pyomo_model():
    """What Ipopt sees (NL -> CasADi) is the Pyomo model, constraint by constraint."""
    problem = Problem.from_mission(load_mission(SURVEY))
    N = 20
    m = tr.build_model(problem, N)
    T, chi, tau = random_point(problem, N, np.random.default_rng(12))
    tr.initialise(m, T, chi, tau)
    compiled = get_backend("casadi").compile_model(m, {})
    x = np.array([v.value for v in compiled.info.variables])
    pyomo_res = np.array([pe.value(c.body) - pe.value(c.upper)
                          for c in compiled.info.constraints])
    np.testing.assert_allclose(compiled.nl_residuals(x), pyomo_res, rtol=0, atol=1e-10)


def test_second_mission_solution_satisfies_defects(survey):
    mission, direct, _ = survey
    assert direct.converged
    problem = Problem.from_mission(mission)
    defects = tr.heun_defects(problem, direct.final_time, direct.state, direct.control)
    assert np.abs(defects).max() < 1e-8
    np.testing.assert_array_equal(direct.state[0], problem.chi0)
    np.testing.assert_allclose(direct.state[-1], problem.chiT, atol=1e-12)
    lo, hi = problem.tau_min, problem.tau_max
    assert np.all(direct.control >= lo - 1e-9) and np.all(direct.control <= hi + 1e-9)


def test_solution_loaded_back_is_what_ipopt_returned():
    problem = Problem.from_mission(load_mission())
    N = 30
    m = tr.build_model(problem, N)
    tr.initialise(m, 12.0, straight_line(problem, N), np.zeros((N, 6)))
    compiled = get_backend("casadi").compile_model(m, {})
    report = compiled.solve()
    assert report.converged
    loaded = np.array([v.value for v in compiled.info.variables])
    np.testing.assert_array_equal(loaded, compiled.last_x)
    assert m.T[0].value == pytest.approx(report.objective, rel=1e-15)
    assert len(m.dual) == 12 * N  # one multiplier per defect


def test_refinement_matches_direct_solve_in_fewer_iterations(survey):
    _, direct, refined = survey
    assert [lv.nodes for lv in refined.levels] == [50, 100]
    assert refined.converged and direct.converged
    assert refined.final_time == pytest.approx(direct.final_time, abs=1e-5)
    # the warm-started last level against the direct solve with its default
    # initialisation (all of its cold starts)
    assert refined.levels[-1].iterations < direct.levels[0].iterations_total
    assert refined.levels[-1].warm_start


def test_smoothing_term_trades_little_time_for_a_smooth_control(survey):
    """docs/model.md section 5. Both are optima of one basin: the smoothed T lies above
    the plain one (which minimises T alone) by at most the term's saving,
    rho (E(tau_plain) - E(tau_smooth)), and the smoothed control varies less.
    """
    mission, _, plain = survey
    problem = Problem.from_mission(mission)
    smooth = solve_nlp(mission, with_overrides(mission.nlp, refine=(50, 100)))
    assert smooth.converged
    last = smooth.levels[-1]
    assert last.smoothing == pytest.approx(mission.nlp.smoothing * smooth.levels[0].final_time,
                                           rel=1e-12) and last.smoothing > 0
    effort = tr.Effort.of(problem)
    E_plain, E_smooth = (effort.value(r.control) for r in (plain, smooth))
    assert last.smoothing_cost == pytest.approx(last.smoothing * E_smooth, rel=1e-12)
    assert plain.final_time - 1e-7 <= smooth.final_time
    assert smooth.final_time <= plain.final_time + last.smoothing * (E_plain - E_smooth)
    # the variation of the thrust, in its ranges: the chattering of the plain optimum
    V_plain, V_smooth = (np.sum((np.diff(r.control, axis=0) / effort.scale) ** 2)
                         for r in (plain, smooth))
    assert V_smooth < 0.5 * V_plain


def test_default_initialisation_on_the_second_mission(survey):
    _, direct, _ = survey
    starts = direct.levels[0].starts
    assert [s.name for s in starts] == ["line", "tilt+++", "tilt+-+", "tilt++0"]
    converged = [s.final_time for s in starts if s.status in ("optimal", "acceptable")]
    # the starts stop at Ipopt's tol 1e-4 and the winner is then polished to tol
    # (docs/methods.md, "Cold starts"): T moves by a fraction of that
    assert direct.final_time == pytest.approx(min(converged), rel=1e-4)
    assert direct.start == direct.levels[0].winner == next(
        s.name for s in starts if s.final_time == min(converged))


def test_costate_estimates_are_stored(paper100):
    _, result = paper100
    assert result.costate.shape == (100, 12)
    assert np.all(np.isfinite(result.costate))
    assert np.abs(result.costate).max() > 0


def test_switching_structure_of_paper_solution(paper100):
    _, result = paper100
    s = result.structure
    assert set(s) == {"X", "Y", "Z", "K", "M", "N"}
    for arcs in s.values():
        assert arcs[0]["start"] == 0.0 and arcs[-1]["end"] == pytest.approx(result.final_time)
        for a, b in zip(arcs, arcs[1:]):
            assert a["end"] == b["start"] and a["kind"] != b["kind"]
    # surge starts at full forward thrust, docs/model.md: bang arcs at the bounds
    assert s["X"][0]["kind"] == "upper"


def test_chattering_is_a_singular_arc_not_a_bang_arc():
    """A stretch that alternates between the bounds every interval (each piece shorter
    than min_duration) is interior, between a true upper and a true lower arc.
    """
    from auvplan.model.structure import switching_structure

    N = 200                                 # h = 0.05 s, min_duration 1 % of T = 0.1 s
    tau = np.zeros((N, 6))
    tau[:60, 0] = 20.0
    tau[60:140, 0] = np.where(np.arange(80) % 2, 20.0, -20.0)  # grid-frequency chatter
    tau[140:, 0] = -20.0
    lo, hi = np.full(6, -20.0), np.full(6, 20.0)
    arcs = switching_structure(np.linspace(0.0, 10.0, N + 1), tau, lo, hi)["X"]
    assert [a["kind"] for a in arcs] == ["upper", "interior", "lower"]
    assert [a["start"] for a in arcs] == pytest.approx([0.0, 3.0, 7.0])
    assert arcs[1]["mean"] == pytest.approx(0.0)


@pytest.mark.skipif(not IpoptExecutableBackend.available(),
                    reason="no ipopt executable on PATH")
def test_ipopt_executable_backend_agrees_with_casadi(paper100):
    mission, result = paper100
    other = solve_nlp(mission, with_overrides(mission.nlp, refine=(100,), solver="ipopt"))
    assert other.final_time == pytest.approx(result.final_time, abs=1e-6)


def test_cli_nlp_writes_result(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(cli, ["nlp", str(SURVEY), "--nodes", "40", "--json", "--quiet"])
    assert res.exit_code == 0, res.stderr
    payload = json.loads(res.stdout)
    assert payload["status"] == "optimal" and payload["nodes"] == 40
    assert payload["output"] == "survey-dive-turn-nlp.h5"
    with h5py.File(tmp_path / payload["output"]) as fh:
        assert fh.attrs["method"] == "nlp" and fh.attrs["status"] == "optimal"
        assert fh.attrs["final_time"] == pytest.approx(payload["final_time"])
        assert fh["trajectory/time"].shape == (41,)
        assert fh["trajectory/state"].shape == (41, 12)
        assert fh["trajectory/control"].shape == (40, 6)
        assert fh["nlp/costate"].shape == (40, 12)
        assert fh["nlp/levels"][0]["nodes"] == 40
        assert "survey-auv" in fh["config/mission"][()].decode()
        assert "X" in fh["structure"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["survey-dive-turn-nlp.h5"]


def test_not_converged_is_reported_and_marked(tmp_path):
    out = tmp_path / "stopped.h5"
    res = CliRunner().invoke(cli, ["nlp", str(SURVEY), "--nodes", "30", "-o", str(out),
                                   "--json", "--quiet"], catch_exceptions=False)
    assert res.exit_code == 0
    mission = tmp_path / "m.yaml"
    mission.write_text(SURVEY.read_text().replace("vehicle: survey_auv.yaml",
                                                  f"vehicle: {CONFIGS / 'survey_auv.yaml'}")
                       .replace("nlp: {}", "nlp: {nodes: 30, max_iter: 3}"))
    res = CliRunner().invoke(cli, ["nlp", str(mission), "-o", str(out), "--json", "--quiet"])
    assert res.exit_code == 3, res.stderr
    payload = json.loads(res.stdout)
    assert payload["status"] == "not_converged" and payload["final_time"] is None
    with h5py.File(out) as fh:
        assert fh.attrs["status"] == "not_converged" and not fh.attrs["converged"]
        assert np.isnan(fh.attrs["final_time"])
        assert "trajectory" not in fh and "last_iterate" in fh


def test_cli_nlp_from_a_plan(tmp_path, monkeypatch):
    """``auvplan nlp --from plan.h5``: the plan (here STPP_2) is one of the starts, it is
    sampled onto the grid close to feasible, and the file records the inputs.
    """
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    assert runner.invoke(cli, ["nlp", str(SURVEY), "--nodes", "40", "-q", "-o",
                               "n.h5"]).exit_code == 0
    assert runner.invoke(cli, ["stpp", "--from", "n.h5", "-p", "2", "--starts", "2", "-q",
                               "-o", "s.h5"]).exit_code == 0
    res = runner.invoke(cli, ["nlp", "--from", "s.h5", "--nodes", "40", "-q", "--json",
                              "-o", "again.h5"])
    assert res.exit_code == 0, res.stderr
    with h5py.File("again.h5") as fh:
        starts = fh["nlp/starts"][()]
        assert starts["name"][0] == b"plan" and len(starts) == 5
        assert starts["status"][0] == b"optimal"
        assert any(str(p).endswith("s.h5") for p in fh.attrs["inputs"])
    nlp40 = json.loads(runner.invoke(cli, ["show", "n.h5", "--json"]).stdout)
    assert json.loads(res.stdout)["final_time"] == pytest.approx(nlp40["final_time"],
                                                                 rel=1e-4)
    # a plan of another mission is refused in one line
    res = runner.invoke(cli, ["nlp", "--from", "s.h5", "--nodes", "40"] + ["paper"])
    assert res.exit_code == 2 and "another mission" in res.stderr


@pytest.mark.parametrize("config", ["paper_mission.yaml", "suite/moving-start.yaml",
                                    "paper_cross_current.yaml", "survey_lawnmower.yaml",
                                    "octo_survey_limited.yaml"])
def test_the_flown_line_nearly_meets_the_dynamics(config):
    """The ``line`` start (docs/methods.md, "Cold starts"): flown along the path, its
    Heun defects are a fraction of those of the line at rest (measured mean ratio 0.20
    to 0.55 on these missions: still water, a moving start, a current, waypoints, a
    thruster vehicle), it keeps the boundary states and waypoints, and its thrust is
    within its bounds.
    """
    from auvplan.methods.nlp.starts import default_starts, leg_times

    problem = Problem.from_mission(load_mission(CONFIGS / config))
    T0 = leg_times(problem)
    nodes = (60,) * problem.legs
    line = default_starts(problem, nodes, T0)[0]
    assert line.name == "line"
    at_rest = straight_line(problem, nodes)
    zero = np.zeros_like(line.control)
    flown, resting = (np.abs(tr.heun_defects(problem, T0, chi, tau, nodes)).mean()
                      for chi, tau in ((line.state, line.control), (at_rest, zero)))
    assert flown < 0.6 * resting
    np.testing.assert_array_equal(line.state[0], problem.chi0)
    np.testing.assert_array_equal(line.state[-1, :12], problem.chiT)
    for w, k in zip(problem.waypoints, tr.junction_nodes(nodes)[1:-1]):
        np.testing.assert_array_equal(line.state[k, w.equal], w.state[w.equal])
    assert np.all(line.control >= problem.tau_min) and np.all(line.control <= problem.tau_max)
    assert np.ptp(line.control) > 0    # thrust, not the zero of the line at rest


def test_a_winner_on_the_cold_floor_is_solved_again_without_it(paper100, monkeypatch):
    """The cold starts search with T >= COLD_TIME_FLOOR times the estimate (10.88 s on
    the paper mission); with the floor raised above the optimum (1.3: 14.1 s against
    12.4552 s) the winner ends on it, and the starts are solved again without it: the
    answer of the solve whose floor (5.4 s) was never in its way, to the polish's
    tolerance, and said so.
    """
    import auvplan.methods.nlp.cold as method

    mission, reference = paper100
    monkeypatch.setattr(method, "COLD_TIME_FLOOR", 1.3)
    said = []
    result = solve_nlp(mission, with_overrides(mission.nlp, refine=(100,)), said.append)
    assert any("cold floor" in m for m in said)
    assert result.converged
    assert result.final_time == pytest.approx(reference.final_time, rel=1e-6)
    assert result.final_time == pytest.approx(PAPER_T100, abs=1e-4)


def test_one_level_is_polished_to_tol(paper100):
    """The cold starts stop at Ipopt's tol 1e-4 (COLD_TOL); a grid of one level is
    then polished to tol: its iterations are counted on top of the starts', and its
    status is the polish's.
    """
    _, result = paper100
    level = result.levels[0]
    assert level.iterations_total > sum(s.iterations for s in level.starts)
    assert level.iterations == level.iterations_total - sum(s.iterations
                                                            for s in level.starts)
    assert level.status == "optimal"


def test_nlp_starts_names_the_cold_starts(paper100):
    """``nlp.starts`` (docs/methods.md, "Cold starts"): the first grid solves those
    default starts only, in the order of COLD_STARTS; the paper mission at N = 100 from
    ``tilt+-+`` and the line alone reaches the optimum of the four (docs/model.md
    section 5) to 1e-5 (polished on this grid, the line and ``tilt+-+`` end at
    12.455241 s, ``tilt+++`` at 12.455228 s: two optima 1.0e-6 apart along the
    singular arcs); a problem without the 12 states of a vehicle, which has the line
    only, keeps it.
    """
    from test_pmp_robust import DoubleIntegrator

    from auvplan.config.settings import COLD_STARTS, NlpSettings
    from auvplan.methods.base import quiet
    from auvplan.methods.nlp.cold import ColdContext, candidates
    from auvplan.methods.nlp.starts import TILT_SIGNS
    from auvplan.model.problem import Problem

    assert COLD_STARTS == ("line", *TILT_SIGNS)
    mission, reference = paper100
    settings = with_overrides(mission.nlp, refine=(100,), starts=("tilt+-+", "line"))
    result = solve_nlp(mission, settings)
    assert [s.name for s in result.levels[0].starts] == ["line", "tilt+-+"]
    assert result.converged
    assert result.final_time == pytest.approx(reference.final_time, rel=1e-5)
    model = DoubleIntegrator()
    problem = Problem(model=model, chi0=np.array([1.0, 0.0]), chiT=np.zeros(2),
                      tau_min=-np.ones(1), tau_max=np.ones(1))
    ctx = ColdContext(problem, backend=None, options={},
                      settings=NlpSettings(starts=("tilt+++",)), T_legs=np.array([2.0]),
                      plan=None, default_starts_too=True, say=quiet, monitor=None,
                      solve_leg=None)
    chosen = candidates(ctx, (20,))
    assert [s.name for s in chosen] == ["line"]
