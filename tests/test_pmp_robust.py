"""Pontryagin check of NLP solutions, and robustness of plans to model uncertainty."""
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from auvplan.cli import cli
from auvplan.config import NlpSettings, load_mission, with_overrides
from auvplan.io import read_result, write_result
from auvplan.nlp.method import solve_nlp, solve_problem
from auvplan import pmp, robust
from auvplan.stpp.method import solve_stpp
from auvplan.verify import verify


class DoubleIntegrator:
    """x'' = u, |u| <= 1: chi = (x, v), G = (0, 1)^T."""

    G = np.array([[0.0], [1.0]])

    def rhs(self, chi, tau, ops=None):
        return [chi[1], tau[0]]

    def rhs_array(self, chi, tau):
        chi, tau = np.asarray(chi, float), np.asarray(tau, float)
        return np.array([chi[1], tau[0] * np.ones_like(chi[1])])


def test_double_integrator_costate_and_switching_function():
    """From (x0, 0) to rest: u = -1 then +1, switch at t_s = sqrt(x0); the normalised
    costate (H = 1) is lambda_x = -1/t_s, lambda_v(t) = -1 + t/t_s = phi(t)."""
    x0 = 1.0
    model = DoubleIntegrator()
    problem = SimpleNamespace(model=model, rhs=model.rhs, chi0=np.array([x0, 0.0]),
                              chiT=np.zeros(2), tau_min=np.array([-1.0]),
                              tau_max=np.array([1.0]))
    res = solve_problem(problem, NlpSettings(refine=(200,), solver="casadi",
                                             initial_times=(2.5,)))
    assert res.converged and res.final_time == pytest.approx(2.0, abs=1e-3)
    report = pmp.check(res, problem, names=("u",))
    ts = np.sqrt(x0)
    t = report.time + 0.5 * np.diff(res.time)              # multipliers sit mid-interval
    away = np.abs(t - ts) > 0.05
    np.testing.assert_allclose(report.costate[away, 1], -1 + t[away] / ts, atol=2e-2)
    np.testing.assert_allclose(report.costate[:, 0], -1 / ts, atol=2e-2)
    np.testing.assert_allclose(report.switching[:, 0], report.costate[:, 1])
    assert report.consistency["u"] == 1.0
    assert report.hamiltonian_mean == pytest.approx(1.0, abs=1e-3)
    assert report.hamiltonian_spread < 1e-2
    assert report.singular_arcs["u"] == []


@pytest.fixture(scope="module")
def paper_chain():
    mission = load_mission()
    return solve_nlp(mission, with_overrides(mission.nlp, refine=(100, 200, 400)))


def test_costate_estimate_converges_with_the_grid(paper_chain):
    """lambda at N = 100, 200 against N = 400, on a common time axis: the error
    shrinks as N grows (no N-dependent scaling of the multipliers)."""
    lc = paper_chain.level_costates

    def on(t_common, N):
        T, lam = lc[N]
        mid = (np.arange(N) + 0.5) * T / N
        return np.column_stack([np.interp(t_common * T, mid, lam[:, i]) for i in range(12)])

    s = np.linspace(0.02, 0.98, 300)
    ref = on(s, 400)
    scale = np.abs(ref).max(axis=0)
    err = {N: np.median(np.abs(on(s, N) - ref) / scale) for N in (100, 200)}
    assert err[200] < err[100] < 0.1


def test_paper_mission_is_a_pontryagin_extremal(paper_chain, tmp_path):
    """Every thrust component sits at the bound its switching function prescribes on
    at least 99 % of the decisive intervals (the paper's solution is bang-bang but
    for singular arcs); H is constant to 2 % (measured relative spread 9.4e-3 at
    N = 400 and 8.3e-4 at N = 4000: it shrinks with the discretisation error); tau_N
    has a singular arc (the paper)."""
    report = pmp.check(paper_chain)
    assert min(report.consistency.values()) >= 0.99
    assert report.hamiltonian_mean == pytest.approx(1.0, abs=0.01)
    assert report.hamiltonian_spread < 0.02
    assert report.singular_arcs["N"], "the paper predicts a singular tau6 arc"
    path = write_result(tmp_path / "n.h5", paper_chain)
    res = CliRunner().invoke(cli, ["check", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    import h5py, json
    assert json.loads(res.stdout)["consistency"]["X"] >= 0.99
    with h5py.File(path) as fh:
        assert fh["pmp/switching_function"].shape == (400, 6)
        assert fh["pmp"].attrs["hamiltonian_spread"] < 0.01
    assert read_result(path).converged                         # the file is still whole
    out = tmp_path / "pmp.png"
    res = CliRunner().invoke(cli, ["plot", str(path), "--pmp", "-o", str(out)])
    assert res.exit_code == 0 and out.exists()
    fig = pmp.plot(paper_chain, report, None)   # each panel: the thrust, and its phi
    for j, ax in enumerate(fig.axes[:6]):
        np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(),
                                      paper_chain.control[:, j])
    for j, ax in enumerate(fig.axes[6:]):
        np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), report.switching[:, j])


@pytest.fixture(scope="module")
def stpp_plan(paper_chain):
    mission = load_mission()
    return solve_stpp(mission, with_overrides(mission.stpp, switches=2, starts=2),
                      nlp=paper_chain)


def test_zero_spread_equals_nominal_reintegration(stpp_plan):
    rows = robust.robustness([stpp_plan], samples=3, spread=0.0, seed=1)
    nominal = verify(stpp_plan)
    np.testing.assert_allclose(rows[0]["position"], nominal.position_error, atol=1e-8)
    assert rows[0]["position_median"] < 1e-7


def test_seed_reproduces_and_jobs_do_not_change_results(stpp_plan):
    a = robust.robustness([stpp_plan], samples=20, spread=0.2, seed=5)
    b = robust.robustness([stpp_plan], samples=20, spread=0.2, seed=5, jobs=2)
    c = robust.robustness([stpp_plan], samples=20, spread=0.2, seed=6)
    # split over processes, each batch has its own DOP853 steps: equal to the tolerance
    np.testing.assert_allclose(a[0]["position"], b[0]["position"], rtol=1e-6)
    assert not np.allclose(a[0]["position"], c[0]["position"])
    again = robust.robustness([stpp_plan], samples=20, spread=0.2, seed=5)
    np.testing.assert_array_equal(a[0]["position"], again[0]["position"])


def test_median_error_grows_with_the_spread(stpp_plan):
    medians = [robust.robustness([stpp_plan], samples=40, spread=s, seed=2)[0]
               ["position_median"] for s in (0.02, 0.05, 0.1, 0.2)]
    assert all(a < b for a, b in zip(medians, medians[1:]))


def test_cli_robust_compares_plans(stpp_plan, paper_chain, tmp_path):
    import json

    a = write_result(tmp_path / "s.h5", stpp_plan)
    b = write_result(tmp_path / "n.h5", paper_chain)
    res = CliRunner().invoke(cli, ["robust", str(a), str(b), "--samples", "10", "--json",
                                   "-o", str(tmp_path / "r.png")])
    assert res.exit_code == 0, res.stderr
    rows = [json.loads(l) for l in res.stdout.splitlines()]
    assert [r["plan"] for r in rows] == ["STPP_2", "NLP N=400"]
    assert (tmp_path / "r.png").exists()
    from auvplan.robust import plot, robustness

    table = robustness([read_result(a), read_result(b)], 10, 0.2)
    fig = plot(table, None, 0.2)                 # one box per plan, of its errors
    labels = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert labels == ["STPP_2", "NLP N=400"]
    lines = fig.axes[0].get_lines()            # per box: box, 2 whiskers, 2 caps, median
    assert len(lines) == 6 * len(table)
    for k, row in enumerate(table):
        assert lines[6 * k + 5].get_ydata()[0] == pytest.approx(np.median(row["position"]))


def test_pontryagin_check_of_an_stpp_plan(stpp_plan, tmp_path):
    """Stationarity in every arc duration gives H = 1 at every arc end, and H is
    constant on constant-thrust arcs of this autonomous system; the terminal
    multipliers carried back through the arcs give a costate whose sign rule the plan
    follows only partly (an STPP plan is not an extremal of the original problem)."""
    import json

    report = pmp.check_stpp(stpp_plan, sub=20)
    assert report.hamiltonian_mean == pytest.approx(1.0, abs=1e-6)
    assert report.hamiltonian_spread < 1e-6
    assert report.consistency["X"] > 0.9               # surge: mostly at its bound
    assert min(report.consistency.values()) < 1.0
    # pieces are the arcs cut in 20: the report is at their ends, and a singular arc
    # runs from the start of its first piece to the end of its last one
    d = np.repeat(np.asarray(stpp_plan.durations) / 20, 20)
    ends = np.cumsum(d)
    np.testing.assert_allclose(report.time, ends, rtol=1e-12)
    bounds = np.concatenate([[0.0], ends])
    for arcs in report.singular_arcs.values():
        for a, b in arcs:
            assert 0.0 <= a < b <= ends[-1] * (1 + 1e-12)
            assert np.min(np.abs(bounds - a)) < 1e-9 and np.min(np.abs(bounds - b)) < 1e-9
    path = write_result(tmp_path / "s.h5", stpp_plan)
    res = CliRunner().invoke(cli, ["check", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["hamiltonian_spread"] < 1e-6
