"""Pontryagin check of NLP and STPP solutions (flying plans on uncertain vehicles:
tests/test_flying.py).
"""
import numpy as np
import pytest
from click.testing import CliRunner

from auvplan.analysis import pmp
from auvplan.cli import cli
from auvplan.config.loader import NlpSettings, load_mission, with_overrides
from auvplan.methods.nlp.method import NlpMethod, solve_nlp
from auvplan.model.dynamics import Dynamics
from auvplan.model.problem import Problem
from auvplan.outputs.hdf5 import read_result, write_result
from auvplan.outputs.plots import plot_pmp


class DoubleIntegrator(Dynamics):
    """x'' = u, |u| <= 1: chi = (x, v), G = (0, 1)^T."""

    G = np.array([[0.0], [1.0]])

    def rhs(self, chi, tau, ops=None):
        return [chi[1], tau[0]]

    def rhs_array(self, chi, tau):
        chi, tau = np.asarray(chi, float), np.asarray(tau, float)
        return np.array([chi[1], tau[0] * np.ones_like(chi[1])])


def test_double_integrator_costate_and_switching_function():
    """From (x0, 0) to rest: u = -1 then +1, switch at t_s = sqrt(x0); the normalised
    costate (H = 1) is lambda_x = -1/t_s, lambda_v(t) = -1 + t/t_s = phi(t).
    """
    x0 = 1.0
    model = DoubleIntegrator()
    problem = Problem(model=model, chi0=np.array([x0, 0.0]), chiT=np.zeros(2),
                      tau_min=np.array([-1.0]), tau_max=np.array([1.0]))
    res = NlpMethod().solve(problem, NlpSettings(refine=(200,), solver="casadi",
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
    # the multipliers estimate the costate to O(h) next to the switch, which falls
    # inside an interval: the spread of H is of the order of h = T / N = 1e-2
    assert report.hamiltonian_spread < 2 * res.final_time / 200
    assert report.singular_arcs["u"] == []


@pytest.fixture(scope="module")
def paper_chain():
    mission = load_mission()
    return solve_nlp(mission, with_overrides(mission.nlp, refine=(100, 200, 400)))


def test_costate_estimate_converges_with_the_grid(paper_chain):
    """lambda at N = 100, 200 against N = 400, on a common time axis: the error
    shrinks as N grows (no N-dependent scaling of the multipliers).
    """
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
    has a singular arc (the paper).
    """
    report = pmp.check(paper_chain)
    assert min(report.consistency.values()) >= 0.99
    assert report.hamiltonian_mean == pytest.approx(1.0, abs=0.01)
    assert report.hamiltonian_spread < 0.02
    assert report.singular_arcs["N"], "the paper predicts a singular tau6 arc"
    path = write_result(tmp_path / "n.h5", paper_chain)
    res = CliRunner().invoke(cli, ["check", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    import json

    import h5py
    assert json.loads(res.stdout)["consistency"]["X"] >= 0.99
    with h5py.File(path) as fh:
        assert fh["pmp/switching_function"].shape == (400, 6)
        assert fh["pmp"].attrs["hamiltonian_spread"] < 0.01
    assert read_result(path).converged                         # the file is still whole
    out = tmp_path / "pmp.png"
    res = CliRunner().invoke(cli, ["plot", str(path), "--pmp", "-o", str(out)])
    assert res.exit_code == 0 and out.exists()
    fig = plot_pmp(paper_chain, report, None)   # each panel: the thrust, and its phi
    for j, ax in enumerate(fig.axes[:6]):
        np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(),
                                      paper_chain.control[:, j])
    for j, ax in enumerate(fig.axes[6:]):
        np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), report.switching[:, j])
