"""STPP_p that does not depend on luck (docs/methods.md, "STPP_p"): `auvplan stpp -p P`
is the sweep's continuation, a wandering start is stopped as dominated with its reason,
and the exact Hessian of the Lagrangian (the `hessian: exact` option) is checked
against central differences of the exact Jacobian (Dymos' check_partials).
"""
import dataclasses

import numpy as np
import pytest
from conftest import CONFIGS

from auvplan.config.loader import load_mission, with_overrides
from auvplan.methods.stpp import warmstart as ws
from auvplan.methods.stpp.method import (
    DOMINATED_FACTOR,
    POLISH_MAX_ITER,
    STALL_WINDOW,
    StartTask,
    _StppExactProblem,
    auv_system,
    path_samples,
    search_stalled,
    solve_series,
    solve_start,
    solve_stpp,
)
from auvplan.methods.stpp.shooting import Shooting, Tolerances
from auvplan.methods.stpp.warmstart import StppStart
from auvplan.model.problem import Problem


def _outcome(r):
    return (r.final_time, [(s.name, s.status, s.iterations) for s in r.starts])


def test_stpp_p_is_the_sweeps_continuation(paper_nlp100):
    """solve_stpp for p = 3 without a previous plan solves 1, 2, 3 as the sweep does:
    the same plan, from the same starts (from-p-1 among them), to the bit.
    """
    mission, nlp = paper_nlp100
    settings = with_overrides(mission.stpp, starts=3)
    sweep = list(solve_series(mission, [1, 2, 3], settings, nlp=nlp))
    alone = solve_stpp(mission, with_overrides(settings, switches=3), nlp=nlp)
    assert _outcome(alone) == _outcome(sweep[-1])
    assert "from-p-1" in [s.name for s in alone.starts]
    assert alone.wall_time >= sweep[-1].wall_time * 0.5   # the whole continuation


def _stpp2_from_the_nlp(paper_nlp100):
    """(mission, problem, a function of the settings and the dominated bound solving
    the paper mission's STPP_2 from the NLP structure).
    """
    mission, nlp = paper_nlp100
    problem = Problem.from_mission(mission)
    d, t = ws.segment(nlp.time, nlp.control, problem.tau_min, problem.tau_max, 3)[:2]
    system = auv_system(problem)

    def solve(settings, bound=None):
        return solve_start(StartTask(system, problem, 2, settings, 0.0, bound),
                           StppStart("nlp-structure", d, t))

    return mission, problem, solve


def test_a_start_above_the_bound_is_stopped_as_dominated(paper_nlp100):
    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    free = common(mission.stpp)
    assert free.status == "optimal" and free.reason == ""
    # a bound below the plan's own T: the start is stopped, and says why
    rec = common(mission.stpp, bound=0.9 * free.final_time)
    assert rec.status == "dominated"
    assert rec.ipopt_status == "User_Requested_Stop"
    assert f"> {DOMINATED_FACTOR:g} T_NLP" in rec.reason
    assert rec.iterations < free.iterations


def test_a_start_at_the_quasi_newton_cap_is_continued_with_the_exact_hessian(paper_nlp100):
    """A start whose limited-memory iterations reach max_iter goes on from its point with
    the exact Hessian (docs/methods.md, "Continuation, dominated starts and the
    Hessian"): with a cap of 8 the paper mission's STPP_2 still ends optimal, at the T
    of the uncapped solve (tol 1e-9), and its record says it was continued.
    """
    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    free = common(mission.stpp)
    assert free.status == "optimal" and free.iterations > 8 and free.reason == ""
    capped = common(with_overrides(mission.stpp, max_iter=8))
    assert capped.status == "optimal"
    assert "continued exact" in capped.reason
    assert capped.final_time == pytest.approx(free.final_time, rel=1e-8)
    # a continuation that reaches the cap too is reported as not converged
    short = common(with_overrides(mission.stpp, max_iter=5))
    assert short.status == "not_converged"
    assert short.ipopt_status == "Maximum_Iterations_Exceeded"
    assert "continued exact" in short.reason


def test_a_failed_quasi_newton_step_is_continued_with_the_exact_hessian(paper_nlp100,
                                                                          monkeypatch):
    """A search that Ipopt stops with Error_In_Step_Computation (seen on the moving
    start's STPP_6, a split start, after 82 quasi-Newton iterations) goes on from its
    last iterate with the exact Hessian, as one at the cap does, and its record says
    so: here the search's first 5 iterations, reported as that failure, then Newton's
    steps to the uncapped solve's T.
    """
    import auvplan.methods.stpp.start as method

    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    free = common(mission.stpp)
    real, calls = method.minimize, []

    def failing_search(problem_, x0, bounds, options, *args, **kw):
        calls.append(options["hessian_approximation"])
        if len(calls) > 1:
            return real(problem_, x0, bounds, options, *args, **kw)
        out = real(problem_, x0, bounds, dict(options, max_iter=5), *args, **kw)
        return dataclasses.replace(out, ipopt_status="Error_In_Step_Computation",
                                   status="error")

    monkeypatch.setattr(method, "minimize", failing_search)
    rec = common(mission.stpp)
    assert calls == ["limited-memory", "exact"]
    assert rec.status == "optimal"
    assert rec.reason == ("limited-memory Hessian stopped by Error_In_Step_Computation,"
                             " continued exact")
    assert rec.final_time == pytest.approx(free.final_time, rel=1e-8)


def _first_stall(history, feasible=1e-5):
    """The iteration at which :func:`search_stalled` first stops ``history``, or None."""
    return next((k for k in range(len(history))
                 if search_stalled(history[:k + 1], feasible)), None)


def test_a_search_is_stalled_when_feasible_and_no_longer_converging():
    """docs/methods.md, "Continuation, dominated starts and the Hessian", on made-up
    (inf_pr, inf_du) histories: a search converging linearly (du x 0.8 per
    iteration: halved every 3.1) never stalls; one whose du stays at 5e-3 from
    iteration 8 on (as the 180-degree turn's STPP_5 did from its 12th on the suite)
    stalls STALL_WINDOW feasible iterations into the plateau; one that keeps leaving
    the feasible set (inf_pr 1e-2 every 7th iteration) does not; nor does a search
    before its first window is full.
    """
    W = STALL_WINDOW
    assert _first_stall([(1e-7, 0.8 ** k) for k in range(100)]) is None
    flat = [(1e-1 * 0.5 ** k, 0.5 ** k) for k in range(8)] + [(1e-6, 5e-3)] * 60
    assert flat[7][1] < 5e-3 * 2   # the best before the plateau: 7.8e-3
    # the plateau is not below half the best before it (3.9e-3 < 5e-3) once the window
    # holds only plateau iterations: at iteration 8 + W - 1
    assert _first_stall(flat) == 8 + W - 1
    # the same plateau with an infeasible iterate in every window
    leaving = [(1e-2 if k % 7 == 0 else pr, du) for k, (pr, du) in enumerate(flat)]
    assert _first_stall(leaving) is None
    # the tolerance of a feasible iterate is the caller's
    assert _first_stall(flat, feasible=1e-7) is None
    assert _first_stall([(0.0, 1.0)] * W) is None


def test_a_stalled_search_is_continued_with_the_exact_hessian(paper_nlp100, monkeypatch):
    """A search that :func:`search_stalled` stops goes on from its iterate with Newton's
    steps, as one at the cap does, and its record names the stall: here a rule that
    stops the paper mission's STPP_2 at iteration 4, then the exact Hessian to the
    uninterrupted solve's T (tol 1e-8).
    """
    import auvplan.methods.stpp.program as program

    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    free = common(mission.stpp)
    assert free.iterations > 4 and "stalled" not in free.reason
    monkeypatch.setattr(program, "search_stalled",
                        lambda history, feasible: len(history) == 5)
    rec = common(mission.stpp)
    assert rec.status == "optimal"
    assert rec.search_iterations == 4
    assert rec.reason.startswith("limited-memory Hessian stalled at iteration 4 ")
    assert rec.reason.endswith(", continued exact")
    assert rec.final_time == pytest.approx(free.final_time, rel=1e-8)


def test_an_acceptable_start_is_continued_with_the_exact_hessian(paper_nlp100):
    """A one-phase start (``search_rtol`` = ``rtol``) that stops at Ipopt's acceptable
    level goes on with the exact Hessian (docs/methods.md, "Continuation, dominated
    starts and the Hessian"): with tol 1e-13, below what arcs integrated to rtol 1e-11
    allow, Newton's steps stop at the acceptable level too, and the record says so;
    the plan is the default solve's.
    """
    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    free = common(mission.stpp)
    one = with_overrides(mission.stpp, search_rtol=mission.stpp.rtol)
    tight = common(with_overrides(one, tol=1e-13))
    assert free.status == "optimal"
    assert tight.status == "acceptable"
    assert tight.search_iterations == 0
    assert "exact Hessian either" in tight.reason
    assert tight.final_time == pytest.approx(free.final_time, rel=1e-8)


def test_after_a_failed_newton_polish_an_acceptable_point_is_kept(paper_nlp100,
                                                                  monkeypatch):
    """A Newton polish that does not converge in POLISH_MAX_ITER iterations is done
    again with the limited-memory Hessian; where that stops at the acceptable level the
    point is kept, not continued with Newton's steps a second time (they were tried
    from next to it; at rtol 1e-10 on the suite such continuations ran to the cap), and
    the record says why. Here tol 1e-13, below what the arcs allow, and the polish cut
    to one Newton iteration: the calls are search, Newton's polish, quasi-Newton polish,
    and the plan is the default solve's (tol 1e-8).
    """
    import auvplan.methods.stpp.start as method

    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    free = common(mission.stpp)
    real, calls = method.minimize, []

    def short_polish(problem_, x0, bounds, options, *args, **kw):
        calls.append(options["hessian_approximation"])
        if options["max_iter"] == POLISH_MAX_ITER:
            options = dict(options, max_iter=1)
        return real(problem_, x0, bounds, options, *args, **kw)

    monkeypatch.setattr(method, "minimize", short_polish)
    rec = common(with_overrides(mission.stpp, tol=1e-13))
    assert calls == ["limited-memory", "exact", "limited-memory"]
    assert rec.status == "acceptable"
    assert rec.reason == (f"Ipopt's acceptable level: tol not reached (the exact "
                             f"Hessian's polish did not converge in {POLISH_MAX_ITER} "
                             "iterations)")
    assert rec.final_time == pytest.approx(free.final_time, rel=1e-8)


def test_the_polish_takes_newton_steps_from_the_search(paper_nlp100):
    """docs/methods.md, "Search and polish": the polish at rtol is Newton's (the exact
    Hessian) from the search's primal-dual point, so the plan is the KKT point next to
    the search's whatever the polish's rtol: T at rtol 1e-10 and 1e-11 (atol scaled)
    within 1e-9 relative, each in a few iterations after the search (optimal at the
    default 1e-11; at 1e-10 the arcs' error is about tol 1e-9 itself, and the polish
    ends optimal or at the acceptable level, saying so, as rounding decides); and with
    tol 1e-13, which arcs integrated to 1e-11 do not allow, the record says the exact
    Hessian stopped at Ipopt's acceptable level.
    """
    mission, problem, common = _stpp2_from_the_nlp(paper_nlp100)
    st = mission.stpp
    out = {}
    for rtol in (1e-10, 1e-11):
        out[rtol] = common(with_overrides(st, rtol=rtol, atol=st.atol * rtol / st.rtol))
        rec = out[rtol]
        if rtol == st.rtol or rec.status == "optimal":
            assert rec.status == "optimal" and rec.reason == ""
        else:
            assert rec.status == "acceptable"
            assert rec.reason.endswith("tol not reached with the exact Hessian")
        assert 0 < rec.iterations - rec.search_iterations <= POLISH_MAX_ITER
    assert out[1e-10].final_time == pytest.approx(out[1e-11].final_time, rel=1e-9)
    tight = common(with_overrides(st, tol=1e-13))
    assert tight.status == "acceptable"
    assert tight.reason.endswith("tol not reached with the exact Hessian")
    assert tight.final_time == pytest.approx(out[1e-11].final_time, rel=1e-8)


@pytest.mark.parametrize("mission_file,p", [("paper_mission.yaml", 2),
                                            ("octo_survey_limited.yaml", 1),
                                            ("../tests/data/waypoint_within.yaml", 0)])
def test_exact_hessian_matches_central_differences_of_the_jacobian(mission_file, p):
    """d2 (w . g) / dz2 of the final state, the path samples of the state limits and a
    waypoint's rows (a `within` row's curvature included), against central differences
    of the exact Jacobian J^T w (step 1e-3 of each variable's size: the Jacobian's own
    integration error, 1e-9 on the sensitivities, bounds the differences' accuracy).
    """
    mission = load_mission(CONFIGS / mission_file)
    problem = Problem.from_mission(mission)
    legs = problem.legs
    arcs = (p + 1,) * legs
    checkpoints = np.cumsum(arcs)[:-1] - 1
    sh = Shooting(auv_system(problem), problem.chi0, sum(arcs) - 1, 0.0,
                  Tolerances(1e-12, 1e-13),
                  path=path_samples((problem.chi_min, problem.chi_max), 3),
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
