"""Every backend sees the same NLP: objective, gradient, constraints, Jacobian and
Hessian of the Lagrangian of the mapped-step path (built from a two-interval model)
against the NL path of the full N-interval model, at a random point (N = 50), with and
without the objective's smoothing term.
"""
import casadi as ca
import numpy as np
import pytest
from conftest import CONFIGS

from auvplan.config.loader import load_mission, with_overrides
from auvplan.methods.nlp import transcription as tr
from auvplan.methods.nlp.backends import get_backend
from auvplan.methods.nlp.mapped import pyomo_order
from auvplan.methods.nlp.method import solve_nlp, straight_line
from auvplan.model.problem import Problem

#: two waypoints, one passed within a distance (its row sum (x - w)^2 <= r^2 is checked)
WAYPOINTS = "../tests/data/waypoint_within.yaml"


def nl_functions(compiled):
    """f, grad f, g, its Jacobian and the Hessian of the Lagrangian of the model read
    by Pyomo's NL writer, differentiated by CasADi (the NL importer's MX graph expanded
    to scalar SX first: the same expressions, its symbolic Hessian ten times cheaper).
    """
    nl = ca.Function("nl", [compiled._x], [compiled._f, compiled._g]).expand()
    x = ca.SX.sym("x", compiled._x.shape[0])
    f, g = nl(x)
    lam = ca.SX.sym("lam", g.shape[0])
    L = ca.dot(lam, g) + f
    return (ca.Function("f", [x], [f, ca.gradient(f, x)]),
            ca.Function("g", [x], [g]), ca.Function("J", [x], [ca.jacobian(g, x)]),
            ca.Function("H", [x, lam], [ca.hessian(L, x)[0]]))


@pytest.mark.parametrize("mission_file,smoothing,energy", [
    ("paper_mission.yaml", 0.0, False), ("survey_dive_turn.yaml", 0.0, False),
    ("paper_mission.yaml", 0.37, False), ("paper_mission.yaml", 0.37, True),
    ("octo_survey_limited.yaml", 0.0, True), (WAYPOINTS, 0.37, False)])
def test_map_backend_evaluates_the_nl_model(mission_file, smoothing, energy):
    import dataclasses

    problem = Problem.from_mission(load_mission(CONFIGS / mission_file))
    if energy:  # J = 0.5 T + 2 E, T <= 20 s (docs/model.md section 4)
        problem = dataclasses.replace(problem, time_weight=0.5, energy_weight=2.0,
                                      final_time_bounds=(-np.inf, 20.0))
    nodes = (50,) if problem.legs == 1 else (20, 13, 17)   # legs: each its own grid
    N = sum(nodes)
    m = tr.build_model(problem, nodes, smoothing)
    rng = np.random.default_rng(31)
    chi = straight_line(problem, nodes) + rng.normal(scale=0.2, size=(N + 1, 12))
    chi[0], chi[-1] = problem.chi0, problem.chiT
    durations = 11.0 * np.asarray(nodes) / N * rng.uniform(0.7, 1.3, len(nodes))
    tr.initialise(m, durations, chi,
                  rng.uniform(problem.tau_min, problem.tau_max, (N, len(problem.tau_min))))
    nl = get_backend("casadi").compile_model(m, {})
    fast = get_backend("casadi-map").compile(problem, nodes, {}, smoothing=smoothing)
    # permutations between the two variable and constraint orders, by Pyomo identity
    variables, constraints = pyomo_order(m)
    pos = {id(v): i for i, v in enumerate(nl.info.variables)}
    perm_x = np.array([pos[id(v)] for v in variables])
    cpos = {id(c): i for i, c in enumerate(nl.info.constraints)}
    perm_g = np.array([cpos[id(c)] for c in constraints])
    # the bounds of the unknowns, read from the two-interval model, are the full model's
    np.testing.assert_array_equal(fast.lb, [-np.inf if v.lb is None else v.lb
                                            for v in variables])
    np.testing.assert_array_equal(fast.ub, [np.inf if v.ub is None else v.ub
                                            for v in variables])
    x_nl = np.array([v.value for v in nl.info.variables])
    x_fast = x_nl[perm_x]
    lam_fast = rng.normal(size=len(perm_g))
    lam_nl = np.empty_like(lam_fast)
    lam_nl[perm_g] = lam_fast
    f1, g1, J1, H1 = nl_functions(nl)
    ff, dff, gf, Jf, Hf = fast.evaluate(x_fast, lam_fast)  # the triplets Ipopt receives
    f_nl, df_nl = (np.array(a).ravel() for a in f1(x_nl))
    assert ff == pytest.approx(float(f_nl[0]), rel=1e-13)
    np.testing.assert_allclose(dff, df_nl[perm_x], rtol=0, atol=1e-12)
    tau = x_fast[fast._tau].reshape(N, len(problem.tau_min))
    T = float(np.sum(x_fast[:len(nodes)]))
    rest = ff - problem.time_weight * T
    if energy:  # b E with E = sum_k h P(u_k), P from problem.energy_rate (numpy)
        E = problem.energy(np.full(N, T / N), tau)
        assert E > 1.0
        rest -= problem.energy_weight * E
    if smoothing:  # the term is there, and is rho times the thrust effort
        assert rest == pytest.approx(smoothing * tr.Effort.of(problem).value(tau), rel=1e-9)
        assert rest > 1e-3
    else:
        assert rest == pytest.approx(0.0, abs=1e-9 * abs(ff))
    np.testing.assert_allclose(gf, np.array(g1(x_nl)).ravel()[perm_g], rtol=0, atol=1e-10)
    Jn = np.array(ca.densify(J1(x_nl)))[np.ix_(perm_g, perm_x)]
    np.testing.assert_allclose(Jf, Jn, rtol=0, atol=1e-10 * max(1.0, np.abs(Jn).max()))
    Hn = np.array(ca.densify(H1(x_nl, lam_nl)))[np.ix_(perm_x, perm_x)]
    np.testing.assert_allclose(Hf, Hn, rtol=0, atol=1e-10 * max(1.0, np.abs(Hn).max()))
    assert np.abs(Hn).max() > 1e-3 and np.abs(Jn).max() > 1e-3


def test_smoothing_term_keeps_the_hessian_pattern_of_the_steps():
    """docs/model.md section 5: the smoothing term adds only diagonal entries, one per
    thrust unknown, so the KKT matrix has the steps' off-diagonal pattern (a term that
    coupled neighbouring intervals doubled a factorisation's cost at N = 16 000).
    """
    problem = Problem.from_mission(load_mission(CONFIGS / "paper_mission.yaml"))
    backend = get_backend("casadi-map")
    plain, smooth = (backend.compile(problem, (30,), {}, smoothing=rho) for rho in (0, 0.5))

    def off_diagonal(c):
        return {(r, k) for r, k in zip(c.hess_rows, c.hess_cols) if r != k}

    assert off_diagonal(smooth) == off_diagonal(plain)
    added = len(smooth.hess_rows) - len(plain.hess_rows)
    assert added == 30 * len(problem.tau_min)
    tau = np.arange(smooth.n)[smooth._tau]
    assert sorted(smooth.hess_rows[-added:]) == sorted(tau)


def test_problems_of_one_structure_share_the_step_kernels():
    """The cold starts' copy with T floored, a problem with other boundary states and
    one of a vehicle with other numbers (the same structure) reuse the step's kernels,
    each with its own bounds read from its model and its own numbers bound to the grid
    loops: the same residuals where the numbers agree, other ones where they do not.
    """
    import dataclasses

    from auvplan.methods.nlp.mapped import step_model
    from auvplan.model.vehicle import VehicleModel

    problem = Problem.from_mission(load_mission(CONFIGS / "paper_mission.yaml"))
    floored = dataclasses.replace(problem, final_time_bounds=(6.0, np.inf))
    other = dataclasses.replace(problem, chiT=problem.chiT + 0.5)
    heavier = dataclasses.replace(problem, model=VehicleModel(dataclasses.replace(
        problem.model.vehicle, mass=2 * problem.model.vehicle.mass)))
    a, b, c, d = (step_model(p) for p in (problem, floored, other, heavier))
    assert a.kernels is b.kernels is c.kernels is d.kernels
    assert b.T_bounds == (6.0, np.inf) and a.T_bounds[0] < 1.0
    np.testing.assert_array_equal(c.chiN_bounds[:, 0], problem.chiT + 0.5)
    z = np.random.default_rng(3).normal(size=(1, a.kernels["g"].nnz_in(0)))
    out = [s.grids["g"](np.empty((1, 12)), z).copy() for s in (a, c, d)]
    np.testing.assert_allclose(out[1], out[0], rtol=1e-15)
    assert np.abs(out[2] - out[0]).max() > 1e-3 * np.abs(out[0]).max()


def test_map_backend_solves_like_the_nl_backend():
    mission = load_mission(CONFIGS / "survey_dive_turn.yaml")
    settings = with_overrides(mission.nlp, refine=(40,))
    a = solve_nlp(mission, with_overrides(settings, solver="casadi"))
    b = solve_nlp(mission, with_overrides(settings, solver="casadi-map"))
    assert a.converged and b.converged
    assert b.final_time == pytest.approx(a.final_time, abs=1e-7)


def test_map_backend_round_trip_of_point_and_multipliers():
    """initialise -> extract gives back what was set (the arrays Ipopt starts from)."""
    problem = Problem.from_mission(load_mission(CONFIGS / "paper_mission.yaml"))
    N = 7
    fast = get_backend("casadi-map").compile(problem, N, {})
    from auvplan.numerics import kernels

    if kernels._compiler() is not None:  # where a compiler exists, the C loops run
        for grid in (fast.g_grid, fast.jac_grid, fast.hess_grid):
            assert isinstance(grid, kernels._GridCompiled)
    rng = np.random.default_rng(5)
    chi, tau = rng.normal(size=(N + 1, 12)), rng.normal(size=(N, 6))
    lam, z = rng.normal(size=(N, 12)), rng.normal(size=(N, 6))
    fast.initialise(9.5, chi, tau, lam, z)
    back = fast.extract()
    assert back.final_time == 9.5
    for a, b in ((back.state, chi), (back.control, tau), (back.costate, lam),
                 (back.bound_dual, z)):
        np.testing.assert_array_equal(a, b)
