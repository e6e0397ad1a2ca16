"""STPP_p that does not depend on luck (docs/methods.md, "STPP_p"): `auvplan stpp -p P`
is the sweep's continuation, a wandering start is stopped as dominated with its reason,
and the exact Hessian of the Lagrangian (the `hessian: exact` option) is checked
against central differences of the exact Jacobian (Dymos' check_partials)."""
import numpy as np
import pytest

from auvplan.config import load_mission, with_overrides
from auvplan.problem import Problem
from auvplan.stpp import warmstart as ws
from auvplan.stpp.method import (DOMINATED_FACTOR, _StppExactProblem, _path_samples,
                                 auv_system, solve_series, solve_shooting, solve_stpp)
from auvplan.stpp.shooting import Shooting
from conftest import CONFIGS


def _outcome(r):
    return (r.final_time, [(s.name, s.status, s.iterations) for s in r.starts])


def test_stpp_p_is_the_sweeps_continuation(paper_nlp100):
    """solve_stpp for p = 3 without a previous plan solves 1, 2, 3 as the sweep does:
    the same plan, from the same starts (from-p-1 among them), to the bit."""
    mission, nlp = paper_nlp100
    settings = with_overrides(mission.stpp, starts=3)
    sweep = list(solve_series(mission, [1, 2, 3], settings, nlp=nlp))
    alone = solve_stpp(mission, with_overrides(settings, switches=3), nlp=nlp)
    assert _outcome(alone) == _outcome(sweep[-1])
    assert "from-p-1" in [s.name for s in alone.starts]
    assert alone.wall_time >= sweep[-1].wall_time * 0.5   # the whole continuation


def _stpp2_from_the_nlp(paper_nlp100):
    """(mission, problem, the positional arguments of solve_shooting up to its settings)
    of the paper mission's STPP_2 from the NLP structure."""
    mission, nlp = paper_nlp100
    problem = Problem.from_mission(mission)
    d, t = ws.segment(nlp.time, nlp.control, problem.tau_min, problem.tau_max, 3)[:2]
    return mission, problem, (auv_system(problem), problem.chi0, problem.chiT,
                              problem.tau_min, problem.tau_max, 2, (d, t))


def test_a_start_above_the_bound_is_stopped_as_dominated(paper_nlp100):
    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    common = common + (mission.stpp,)
    free = solve_shooting(*common, problem=problem)
    assert free["status"] == "optimal" and free["reason"] == ""
    # a bound below the plan's own T: the start is stopped, and says why
    rec = solve_shooting(*common, problem=problem, bound=0.9 * free["final_time"])
    assert rec["status"] == "dominated"
    assert rec["ipopt_status"] == "User_Requested_Stop"
    assert f"> {DOMINATED_FACTOR:g} T_NLP" in rec["reason"]
    assert rec["iterations"] < free["iterations"]


def test_a_start_at_the_quasi_newton_cap_is_continued_with_the_exact_hessian(paper_nlp100):
    """A start whose limited-memory iterations reach max_iter goes on from its point with
    the exact Hessian (docs/methods.md, "Continuation, dominated starts and the
    Hessian"): with a cap of 8 the paper mission's STPP_2 still ends optimal, at the T
    of the uncapped solve (tol 1e-9), and its record says it was continued."""
    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    free = solve_shooting(*common, mission.stpp, problem=problem)
    assert free["status"] == "optimal" and free["iterations"] > 8 and free["reason"] == ""
    capped = solve_shooting(*common, with_overrides(mission.stpp, max_iter=8),
                            problem=problem)
    assert capped["status"] == "optimal"
    assert "continued exact" in capped["reason"]
    assert capped["final_time"] == pytest.approx(free["final_time"], rel=1e-8)
    # a continuation that reaches the cap too is reported as not converged
    short = solve_shooting(*common, with_overrides(mission.stpp, max_iter=5),
                           problem=problem)
    assert short["status"] == "not_converged"
    assert short["ipopt_status"] == "Maximum_Iterations_Exceeded"
    assert "continued exact" in short["reason"]


def test_an_acceptable_start_is_continued_with_the_exact_hessian(paper_nlp100):
    """A start that stops at Ipopt's acceptable level goes on with the exact Hessian
    (docs/methods.md, "Continuation, dominated starts and the Hessian"): with tol
    1e-13, below what arcs integrated to rtol 1e-11 allow, Newton's steps stop at the
    acceptable level too, and the record says so; the plan is the default solve's."""
    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    free = solve_shooting(*common, mission.stpp, problem=problem)
    tight = solve_shooting(*common, with_overrides(mission.stpp, tol=1e-13),
                           problem=problem)
    assert free["status"] == "optimal"
    assert tight["status"] == "acceptable"
    assert "exact Hessian either" in tight["reason"]
    assert tight["iterations"] > free["iterations"]
    assert tight["final_time"] == pytest.approx(free["final_time"], rel=1e-8)


@pytest.mark.parametrize("mission_file,p", [("paper_mission.yaml", 2),
                                            ("octo_survey_limited.yaml", 1),
                                            ("../tests/data/waypoint_within.yaml", 0)])
def test_exact_hessian_matches_central_differences_of_the_jacobian(mission_file, p):
    """d2 (w . g) / dz2 of the final state, the path samples of the state limits and a
    waypoint's rows (a `within` row's curvature included), against central differences
    of the exact Jacobian J^T w (step 1e-3 of each variable's size: the Jacobian's own
    integration error, 1e-9 on the sensitivities, bounds the differences' accuracy)."""
    mission = load_mission(CONFIGS / mission_file)
    problem = Problem.from_mission(mission)
    legs = problem.legs
    arcs = (p + 1,) * legs
    checkpoints = np.cumsum(arcs)[:-1] - 1
    sh = Shooting(auv_system(problem), problem.chi0, sum(arcs) - 1, 0.0, 1e-12, 1e-13,
                  path=_path_samples((problem.chi_min, problem.chi_max), 3),
                  checkpoints=checkpoints)
    n = sh.n_arcs
    rng = np.random.default_rng(7)
    z = sh.join(rng.uniform(1.0, 3.0, n), rng.uniform(problem.tau_min, problem.tau_max,
                                                      (n, len(problem.tau_min))))
    exact = _StppExactProblem(sh, problem)
    m = sh.system.nx + sh.n_path + exact.n_waypoint_rows
    lam = rng.normal(size=m)
    H = np.zeros((sh.nz, sh.nz))
    H[exact.hessianstructure()] = exact.hessian(z, lam, 1.0)
    H = H + H.T - np.diag(np.diag(H))

    def grad(zz):
        J = exact.jacobian(zz).reshape(-1, sh.nz)
        return lam @ J[:m]

    fd = np.zeros_like(H)
    for k in range(sh.nz):
        h = 1e-3 * max(1.0, abs(z[k]))
        e = np.zeros(sh.nz)
        e[k] = h
        fd[:, k] = (grad(z + e) - grad(z - e)) / (2 * h)
    fd = 0.5 * (fd + fd.T)
    assert np.abs(H).max() > 1e-3
    assert np.abs(H - fd).max() <= 2e-3 * np.abs(H).max()


def test_exact_hessian_solves_to_the_same_plan(paper_nlp100):
    mission, nlp = paper_nlp100
    settings = with_overrides(mission.stpp, switches=2, starts=2)
    lbfgs = solve_stpp(mission, settings, nlp=nlp, previous=None)
    exact = solve_stpp(mission, with_overrides(settings, hessian="exact"), nlp=nlp)
    assert lbfgs.converged and exact.converged
    assert exact.final_time == pytest.approx(lbfgs.final_time, rel=1e-8)
    assert exact.options["hessian_approximation"] == "exact"
