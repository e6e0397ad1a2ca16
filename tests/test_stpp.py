"""STPP_p: the shooting derivatives, a problem with a known answer, the paper mission."""
import json

import casadi as ca
import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from auvplan.cli import cli
from auvplan.config.loader import StppSettings, load_mission, with_overrides
from auvplan.methods.stpp import warmstart as ws
from auvplan.methods.stpp.method import StartTask, auv_system, solve_start, solve_stpp, split_name
from auvplan.methods.stpp.shooting import (
    SENSITIVITY_ATOL_FACTOR,
    ArcSystem,
    InvalidPoint,
    Shooting,
    Tolerances,
)
from auvplan.methods.stpp.warmstart import StppStart
from auvplan.model.problem import Problem

#: docs/model.md section 5: the paper's N = 4000 optimum, the best known value of the
#: continuous problem (STPP integrates the continuous dynamics).
PAPER_T_OPT = 12.441


def double_integrator():
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 1)
    return ArcSystem(ca.Function("di", [x, u], [ca.vertcat(x[1], u[0])]))


def central_differences(sh, z, step):
    cols = []
    for k in range(z.size):
        e = np.zeros_like(z)
        e[k] = step
        cols.append((sh.evaluate(z + e).final_state - sh.evaluate(z - e).final_state) / (2 * step))
    return np.column_stack(cols)


@pytest.mark.parametrize("ramp", [0.0, 0.4])
def test_sensitivity_jacobian_matches_finite_differences(ramp):
    problem = Problem.from_mission(load_mission())
    rng = np.random.default_rng(21)
    sh = Shooting(auv_system(problem), problem.chi0, switches=2, ramp=ramp,
                  tol=Tolerances(1e-13, 1e-14))
    z = sh.join(rng.uniform(0.5, 2.0, 3),
                rng.uniform(problem.tau_min, problem.tau_max, size=(3, 6)))
    J = sh.evaluate(z).jacobian
    J_fd = central_differences(sh, z, 1e-4)
    scale = np.abs(J).max(axis=0)            # per column: durations and thrusts differ
    np.testing.assert_allclose(J, J_fd, rtol=1e-6, atol=1e-6 * scale.max())
    assert np.all(np.abs(J - J_fd) <= 1e-6 * scale + 1e-9)


@pytest.mark.parametrize("T, rtol", [(5.0, 1e-8), (20.0, 1e-11), (56.0, 1e-8)])
def test_the_leading_arc_without_phi_is_as_accurate_as_the_full_variational_arc(T, rtol):
    """The first arc (its start moves with no unknown) is integrated without Phi
    (auvplan/methods/stpp/shooting.py; docs/performance.md, "The first arc without its
    transition matrix"): on arcs of the paper vehicle its state and Psi are as close
    to an rtol 1e-13 reference as those of the full variational equations (x, Phi,
    Psi) in tolerance units (at most 8 x their error plus rtol |y|; measured 0.06 to
    0.8 x here, up to 5.3 x on Psi of other arcs), in as many steps within 15 %
    (measured: 0 to 8 % more), and its duration column is f at the arc's end.
    """
    problem = Problem.from_mission(load_mission())
    system = auv_system(problem)
    atol = rtol / 10
    sh = Shooting(system, problem.chi0, switches=0, tol=Tolerances(rtol, atol))
    u = np.array([20.0, -20.0, 50.0, -5.0, 5.0, -5.0])
    sh.keep_dense = True
    value = sh.evaluate(sh.join([T], [u]))
    leading = sh._dense[0][1]
    assert leading.y_old.shape[1] == 12 + 12 * 6      # no Phi integrated
    assert sh.trace[0][1] is None
    y0 = _variational_start(problem, 6)
    tol = np.full(y0.size, atol * SENSITIVITY_ATOL_FACTOR)
    tol[:12] = atol
    full = system.integrate_arc(u, y0, T, rtol, tol, keep=True)
    ref = system.integrate_arc(u, y0, T, 1e-13, tol * 1e-3).y
    x_ref, Psi_ref = ref[:12], ref[12 + 144:].reshape((12, 6), order="F")
    x_full, Psi_full = full.y[:12], full.y[12 + 144:].reshape((12, 6), order="F")
    Psi = value.jacobian[:, 1:]
    for got, fl, rf in ((value.final_state, x_full, x_ref), (Psi, Psi_full, Psi_ref)):
        assert (np.abs(got - rf).max()
                <= 8 * np.abs(fl - rf).max() + rtol * np.abs(rf).max())
    np.testing.assert_allclose(value.jacobian[:, 0], system.f(value.final_state, u),
                               rtol=1e-12, atol=1e-14)
    assert abs(leading.count - full.steps.count) <= 0.15 * full.steps.count


def test_minimum_time_double_integrator():
    """x'' = u, |u| <= 1, from (x0, 0) to rest at 0: bang-bang, one switch at the
    midpoint, t* = 2 sqrt(x0).
    """
    x0 = 2.25
    settings = StppSettings(tol=1e-10)
    problem = Problem(model=None, chi0=np.array([x0, 0.0]), chiT=np.zeros(2),
                      tau_min=np.array([-1.0]), tau_max=np.array([1.0]))
    rec = solve_start(StartTask(double_integrator(), problem, 1, settings, 0.0),
                      StppStart("guess", np.array([1.0, 1.0]), np.array([[-0.5], [0.5]])))
    assert rec.status == "optimal"
    assert rec.final_time == pytest.approx(2 * np.sqrt(x0), abs=1e-7)
    np.testing.assert_allclose(rec.durations, [np.sqrt(x0)] * 2, atol=1e-6)
    np.testing.assert_allclose(rec.thrusts.ravel(), [-1.0, 1.0], atol=1e-6)


def test_invalid_domain_stops_the_arc():
    problem = Problem.from_mission(load_mission())
    sh = Shooting(auv_system(problem), problem.chi0, switches=0)
    # full pitch moment for a long time drives theta through pi/2
    z = sh.join([30.0], [[0, 0, 0, 0, 5.0, 0]])
    with pytest.raises(InvalidPoint):
        sh.evaluate(z)


def _variational_start(problem, n_psi):
    """y(0) of the variational equations: the mission's start, Phi = I, Psi = 0."""
    return np.concatenate([problem.chi0, np.eye(12).ravel(), np.zeros(12 * n_psi)])


@pytest.mark.parametrize("kind", ["arc", "ramp"])
def test_compiled_dop853_is_scipys_dop853(kind, monkeypatch):
    """The C stepper (auvplan/dop853.c, SciPy's tableau, step control and dense output)
    against SciPy's DOP853 stepping the same right-hand side from Python, on a constant
    arc and on a ramp of the paper vehicle at full thrust: both within tolerance units
    of an rtol 1e-13 reference (the error of each at most twice the other's, plus
    rtol |y|), the same steps within one (the step-size controller amplifies rounding
    differences of the error estimate), the dense samples and every
    recorded step's interpolant as close to the reference as SciPy's.
    """
    from scipy.integrate import solve_ivp

    from auvplan.numerics import dop853, kernels

    problem = Problem.from_mission(load_mission())
    system = auv_system(problem)
    u = np.array([20.0, -20.0, 50.0, -5.0, 5.0, -5.0])
    if kind == "arc":
        fn, p, T, y0 = system._arc, u, 5.0, _variational_start(problem, 6)
        compiled = system.integrate_arc
    else:
        fn, p, T = system._ramp, np.concatenate([u, -0.5 * u, [1 / 0.7]]), 0.7
        y0, compiled = _variational_start(problem, 12), system.integrate_ramp
    if kernels._compiler() is not None:   # where a compiler exists, the C stepper runs
        assert isinstance(compiled, dop853._Dop853Compiled)
    rtol = 1e-11
    atol = np.full(y0.size, 1e-8)
    atol[:12] = 1e-12
    at = np.array([0.1, 0.37, 0.5, 0.99]) * T
    call = kernels.fast_function(fn)
    full = np.concatenate([p, system.parameters])   # the kernel's p ends with theta
    ref = solve_ivp(lambda t, y: call(y, full, t), (0.0, T), y0, method="DOP853",
                    rtol=1e-13, atol=1e-15, dense_output=True)
    c = compiled(p, y0, T, rtol, atol, at=at, keep=True)
    s = dop853._reference_dop853(lambda t, y: call(y, full, t), y0, T, rtol, atol, at=at,
                                  keep=True)
    units = rtol * np.abs(ref.y[:, -1]).max()
    err_c = np.abs(c.y - ref.y[:, -1]).max()
    err_s = np.abs(s.y - ref.y[:, -1]).max()
    assert err_c <= 2 * err_s + units and err_s <= 2 * err_c + units
    assert abs(c.n_steps - s.n_steps) <= 1 and c.n_steps == c.steps.count
    err_at = np.abs(c.samples - ref.sol(at).T).max()
    assert err_at <= 2 * np.abs(s.samples - ref.sol(at).T).max() + units
    # every recorded step's interpolant, at its midpoint, against the reference
    dense = [max(np.abs(d(0.5 * (a + b)) - ref.sol(0.5 * (a + b))).max()
                 for a, b, d in run.steps.interpolants()) for run in (c, s)]
    assert dense[0] <= 2 * dense[1] + units
    # without a compiler: SciPy's own DOP853 steps it, the same numbers
    monkeypatch.setenv("AUVPLAN_NO_CODEGEN", "1")
    monkeypatch.setattr(kernels, "_LIBS", {})
    fallback = dop853.dop853_function(fn, parameters=system.parameters)
    assert isinstance(fallback, dop853._Dop853Fallback)
    np.testing.assert_array_equal(fallback(p, y0, T, rtol, atol, at=at).y, s.y)


def test_chained_pieces_are_the_pieces_one_after_another():
    """kernels chain (the exact Hessian's adjoint: pieces with their own parameters,
    jumps between them, samples in each, in one C call) against the same pieces
    integrated one call after another: equal to the bit (the same stepper, the same
    inputs).
    """
    from auvplan.numerics import dop853

    problem = Problem.from_mission(load_mission())
    system = auv_system(problem)
    rng = np.random.default_rng(11)
    K, G = 3, 4
    P = rng.uniform(problem.tau_min, problem.tau_max, (K, 6))
    lengths = np.array([0.4, 1.1, 0.7])
    jumps = np.zeros((K, 228))
    jumps[1, :12] = rng.normal(scale=0.01, size=12)
    at = np.sort(rng.uniform(0.05, 0.95, (K, G)), axis=1) * lengths[:, None]
    y0 = _variational_start(problem, 6)
    chained = system.integrate_arc.chain(P, lengths, jumps, y0, 1e-10, 1e-8, 1e-3, at)
    alone = dop853._chain_in_python(system.integrate_arc, P, lengths, jumps, y0,
                                     dop853.ChainTolerances(1e-10, 1e-8, 1e-3), at)
    np.testing.assert_array_equal(chained[0], alone[0])
    np.testing.assert_array_equal(chained[1], alone[1])


def test_compiled_dop853_stops_where_scipy_stops():
    """Leaving the domain (|theta| >= pi/2 - 0.01, full pitch moment for 30 s) stops
    both steppers with the same reason.
    """
    from auvplan.numerics import dop853, kernels

    problem = Problem.from_mission(load_mission())
    system = auv_system(problem)
    u = np.array([0, 0, 0, 0, 5.0, 0])
    y0 = _variational_start(problem, 6)
    call = kernels.fast_function(system._arc)
    full = np.concatenate([u, system.parameters])
    runs = [lambda: system.integrate_arc(u, y0, 30.0, 1e-11, 1e-12, domain=system.domain),
            lambda: dop853._reference_dop853(lambda t, y: call(y, full, t), y0, 30.0,
                                              1e-11, 1e-12, domain=system.domain)]
    for run in runs:
        with pytest.raises(dop853.IntegrationError) as err:
            run()
        assert err.value.reason == "domain"


def test_segmentation_recovers_a_piecewise_constant_control():
    t = np.linspace(0, 10, 101)
    tau = np.zeros((100, 6))
    tau[:30, 0], tau[30:75, 0], tau[75:, 0] = 20, -20, 5
    lo, hi = -20 * np.ones(6), 20 * np.ones(6)
    d, th, cost = ws.segment(t, tau, lo, hi, 3)
    np.testing.assert_allclose(d, [3.0, 4.5, 2.5])
    np.testing.assert_allclose(th[:, 0], [20, -20, 5])
    assert cost == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("pieces", [1, 2, 3, 4])
def test_segmentation_is_the_best_of_every_choice_of_cuts(pieces):
    """The dynamic programme against enumeration: on a random grid and control, no set
    of cuts has a smaller cost (time-weighted squared error of the bound-scaled
    control), and its cost is the one reported.
    """
    import itertools

    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 1.0, 9))])
    tau = rng.uniform(-1, 1, (9, 2))
    lo, hi = -np.ones(2), np.ones(2)
    d, _, cost = ws.segment(t, tau, lo, hi, pieces)

    def cost_of(cuts):
        total = 0.0
        for a, b in zip(cuts[:-1], cuts[1:]):
            w = np.diff(t)[a:b]
            mean = np.average(tau[a:b], axis=0, weights=w)
            total += float(np.sum(w[:, None] * (tau[a:b] - mean) ** 2))
        return total

    best = min(cost_of((0, *inner, 9))
               for inner in itertools.combinations(range(1, 9), pieces - 1))
    assert cost == pytest.approx(best, rel=1e-12, abs=1e-12)
    assert d.sum() == pytest.approx(t[-1], rel=1e-14) and np.all(d > 0)
    # one programme for several counts (a series' p = 1..6): each count's row is the
    # segmentation alone, to the bit
    table = ws.segmentations(t, tau, lo, hi, [4, pieces, 1])
    assert set(table) == {1, pieces, 4}
    np.testing.assert_array_equal(table[pieces][0], d)
    assert table[pieces][2] == cost


def test_long_grids_are_averaged_into_blocks_exactly_as_numpy_averages():
    """A grid above MAX_DP_INTERVALS is averaged down before the DP; each block is the
    time-weighted mean np.average gives, to the last bit (the starts do not depend on
    how the averaging is coded).
    """
    rng = np.random.default_rng(5)
    n = 3 * ws.MAX_DP_INTERVALS + 7
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.02, n))])
    tau = rng.uniform(-50, 50, (n, 6))
    bt, btau = ws._blocks(t, tau)
    assert len(btau) == ws.MAX_DP_INTERVALS
    edges = np.searchsorted(t, bt)
    expected = [np.average(tau[a:b], axis=0, weights=np.diff(t)[a:b])
                for a, b in zip(edges[:-1], edges[1:])]
    np.testing.assert_array_equal(btau, expected)


def test_the_continuation_splits_every_arc_of_the_previous_plan():
    """docs/methods.md, "The splits of the previous plan": the starts of
    rank 0, 1, 2 split each arc of a three-arc plan once, in the order of how much
    better two constants represent the NLP control on the arc than one (rank 0 is the
    single from-p-1 start of before), each at the NLP's own switch inside it; the
    total duration and the other arcs are kept, and the leg version has no rank past
    the last arc.
    """
    t = np.linspace(0, 10, 101)
    tau = np.zeros((100, 6))
    tau[:40, 0] = 20                                # arc 0: constant
    tau[40:55, 0], tau[55:70, 0] = -20, 10          # arc 1: a jump of 30 at t = 5.5
    tau[70:85, 0], tau[85:, 0] = 5, -5              # arc 2: a jump of 10 at t = 8.5
    lo, hi = -20 * np.ones(6), 20 * np.ones(6)
    durations = np.array([4.0, 3.0, 3.0])
    thrusts = np.zeros((3, 6))
    thrusts[:, 0] = [20, -5, 0]
    splits = ws.split_arcs(durations, thrusts, t, tau, lo, hi)
    assert len(splits) == 3
    split, cut = [], []
    for d, th in splits:
        assert d.shape == (4,) and th.shape == (4, 6)
        assert d.sum() == pytest.approx(10.0, rel=1e-14)
        i = next(k for k in range(3) if not np.isclose(d[k], durations[k]))
        split.append(i)
        cut.append(d[:i].sum() + d[i])
        kept = [k for k in range(3) if k != i]
        np.testing.assert_array_equal(np.delete(d, [i, i + 1]), durations[kept])
        np.testing.assert_array_equal(np.delete(th, [i, i + 1], axis=0), thrusts[kept])
    assert split == [1, 2, 0]
    assert cut[0] == pytest.approx(5.5) and cut[1] == pytest.approx(8.5)
    ends = np.array([0, 100])
    legs = ws.split_arcs_legs(durations, thrusts, ws.NlpControl(t, tau, ends), lo, hi, (3,),
                              count=4)
    assert len(legs) == 3                           # no rank past the last arc
    for k, (d, th) in enumerate(splits):
        np.testing.assert_array_equal(legs[k][0], d)
        np.testing.assert_array_equal(legs[k][1], th)


def test_a_split_of_the_mirror_twin_moves_towards_the_mirrored_nlp():
    """docs/methods.md, "Search and polish" (the transit's STPP_3): a plan of p - 1
    whose Y and N are the NLP's with the other sign (the mirror twin a symmetric
    mission has) is split towards the NLP's control reflected in those components, not
    towards a mix of the twins; a plan that is not a twin sees the NLP as it is, and
    Z, whose bounds are not centred on 0, is reflected about their middle if at all.
    """
    t = np.linspace(0, 10, 101)
    lo, hi = -20 * np.ones(6), 20 * np.ones(6)
    lo[2], hi[2] = 0.0, 50.0
    tau = np.zeros((100, 6))
    tau[:, 0] = np.where(t[:-1] < 3, 20, np.where(t[:-1] < 6, -20, 20))  # X: jumps at 3
    tau[:, 1] = np.where(t[:-1] < 6, 20, -20)        # Y: mirrored in the twin
    tau[:, 5] = np.where(t[:-1] < 6, 5, -5)          # N: mirrored in the twin
    tau[:, 2] = 40.0
    durations = np.array([6.0, 4.0])
    twin = np.array([[0, -20, 40, 0, 0, -5], [20, 20, 40, 0, 0, 5]], float)
    s_grid = (t - t[0]) / (t[-1] - t[0])
    bounds = np.array([0.0, 0.6, 1.0])
    seen = ws.mirrored_to(tau, s_grid, bounds, twin, lo, hi)
    np.testing.assert_array_equal(seen[:, [0, 2, 3, 4]], tau[:, [0, 2, 3, 4]])
    np.testing.assert_array_equal(seen[:, [1, 5]], -tau[:, [1, 5]])
    same = twin * np.array([1, -1, 1, 1, 1, -1])
    np.testing.assert_array_equal(ws.mirrored_to(tau, s_grid, bounds, same, lo, hi), tau)
    tau_z = tau.copy()
    tau_z[60:, 2] = 20.0          # Z: the NLP's 40 (above the middle, 25), then 20
    low_z = twin.copy()
    low_z[:, 2] = [10, 40]        # the plan's the other way round: reflected about 25
    flipped = ws.mirrored_to(tau_z, s_grid, bounds, low_z, lo, hi)
    np.testing.assert_allclose(flipped[:, 2], 50.0 - tau_z[:, 2])
    # the split of the twin's first arc at the NLP's jump of X (t = 3): Y and N of both
    # halves stay the twin's (towards the reflected NLP, which agrees), not 0
    d, th = ws.split_arcs(durations, twin, t, tau, lo, hi)[0]
    assert d[0] == pytest.approx(3.0) and d[:2].sum() == pytest.approx(6.0)
    np.testing.assert_allclose(th[:2, 1], [-20.0, -20.0])
    np.testing.assert_allclose(th[:2, 5], [-5.0, -5.0])


def test_of_starts_at_the_same_optimum_the_best_converged_wins():
    """docs/methods.md, "STPP_p": the smallest objective wins; within TIE of it (the
    same optimum) an ``optimal`` start before an ``acceptable`` one, then the smallest
    constraint violation; a start better by more than TIE wins whatever its status.
    """
    from auvplan.methods.stpp.method import TIE, best_converged
    from auvplan.methods.stpp.start import StartRecord

    def rec(name, objective, status, violation):
        return StartRecord(name=name, status=status, ipopt_status="", reason="",
                           final_time=objective, objective=objective,
                           durations=np.zeros(1), thrusts=np.zeros((1, 6)), ramps=None,
                           iterations=0, search_iterations=0, multipliers=np.zeros(12),
                           constraint_violation=violation, integrations=0)

    T = 13.714970846
    same = [rec("a", T, "acceptable", 4e-10), rec("b", T * (1 + 0.3 * TIE), "acceptable",
                                                  9e-11),
            rec("c", T * (1 + 0.6 * TIE), "acceptable", 2e-10)]
    assert best_converged(same).name == "b"
    assert best_converged(same + [rec("d", T * (1 + 0.9 * TIE), "optimal", 5e-10)]
                          ).name == "d"
    apart = same + [rec("e", T * (1 - 10 * TIE), "acceptable", 8e-10)]
    assert best_converged(apart).name == "e"


@pytest.fixture(scope="module")
def paper_sweep(paper_nlp100):
    mission, nlp = paper_nlp100
    out, prev = {}, None
    for p in (1, 2, 3):
        prev = solve_stpp(mission, with_overrides(mission.stpp, switches=p, starts=3),
                          nlp=nlp, previous=prev)
        out[p] = prev
    return nlp, out


def test_paper_mission_stpp_times(paper_sweep):
    nlp, res = paper_sweep
    times = [res[p].final_time for p in (1, 2, 3)]
    assert all(res[p].converged for p in res)
    assert times[0] >= times[1] >= times[2]                       # weakly decreasing in p
    assert all(t > PAPER_T_OPT for t in times)                    # above the optimum
    assert all(t > nlp.final_time for t in times)                 # and the N = 100 NLP
    assert times[2] <= 1.04 * PAPER_T_OPT                         # STPP_3 within 4 %
    for p in res:
        assert res[p].terminal_error < 1e-6
        assert res[p].durations.shape == (p + 1,) and res[p].thrusts.shape == (p + 1, 6)
        # an acceptable start meets the terminal constraints as tightly as an optimal
        # one (Ipopt's own acceptable level allows 1e-2): constr_viol_tol of the solve
        tol = res[p].options["constr_viol_tol"]
        assert tol <= 1e-9
        for s in res[p].starts:
            if s.status in ("optimal", "acceptable"):
                assert s.constraint_violation <= tol, (p, s.name, s.status)


def test_search_then_polish_meets_the_terminal_state_as_one_phase_does(paper_sweep):
    """docs/methods.md, "Search and polish": a start searched with its arcs integrated
    to rtol 1e-6 and polished at the default rtol 1e-11 ends where the one-phase solve
    ends: T to 1e-8 relative, the plan re-flown at rtol 1e-13 within 1e-8 of chi_T
    (a one-phase solve at rtol 1e-6, the search's tolerance, misses it by more).
    """
    _, res = paper_sweep
    problem = Problem.from_mission(load_mission())
    system = auv_system(problem)
    start = StppStart("stretched", res[2].durations * 1.05, res[2].thrusts)

    def solve(**kw):
        return solve_start(StartTask(system, problem, 2, StppSettings(**kw), 0.0), start)

    def terminal_error(rec):
        sh = Shooting(system, problem.chi0, 2, tol=Tolerances(1e-13, 1e-14))
        x = sh.evaluate(sh.join(rec.durations, rec.thrusts)).final_state
        return float(np.abs(x - problem.chiT).max())

    one = solve(search_rtol=StppSettings().rtol)          # not above rtol: one phase
    two = solve(search_rtol=1e-6)
    loose = solve(rtol=1e-6, atol=1e-7, search_rtol=1e-6)
    assert one.search_iterations == 0 and loose.search_iterations == 0
    assert one.status in ("optimal", "acceptable")
    assert two.status in ("optimal", "acceptable")
    assert 0 < two.search_iterations < two.iterations     # both phases ran
    assert two.final_time == pytest.approx(one.final_time, rel=1e-8)
    assert terminal_error(one) < 1e-8 and terminal_error(two) < 1e-8
    assert terminal_error(loose) > 1e-8


def _outcome(result):
    return (result.status, result.final_time, result.durations.tolist(),
            result.thrusts.tolist(),
            [(s.name, s.status, s.iterations, s.final_time) for s in result.starts])


def test_series_shares_the_workers_and_gives_what_one_solve_after_another_gives(
        paper_sweep, paper_nlp100):
    """solve_series over p = 1..3 on two workers (the starts of every p queued
    together) against solve_stpp called for each p with the previous result (the
    fixture): the same starts, iterations and plans, to the bit. Given the results of
    p = 1, 2 as known, only p = 3 is solved, from the known p = 2.
    """
    from auvplan.methods.stpp.method import solve_series

    mission, nlp = paper_nlp100
    _, res = paper_sweep
    settings = with_overrides(mission.stpp, starts=3, jobs=2)
    series = list(solve_series(mission, [1, 2, 3], settings, nlp=nlp))
    assert [r.switches for r in series] == [1, 2, 3]
    for r in series:
        assert _outcome(r) == _outcome(res[r.switches])
    # after the NLP's structure and its bang-bang variant, the plan of p = 2 split at
    # its starts - 1 best-ranked arcs (docs/methods.md, "The splits of the previous
    # plan"); the perturbed variants fill in where that plan has fewer arcs
    n_split = min(settings.starts - 1, int(np.count_nonzero(series[1].durations > 0)))
    fill = ["perturbed-1"][: max(settings.starts - 2 - n_split, 0)]
    assert [s.name for s in series[2].starts] == (
        ["nlp-structure", "bang-bang"] + [split_name(k) for k in range(n_split)] + fill)
    assert [s.name for s in series[0].starts] == ["nlp-structure", "bang-bang",
                                                  "perturbed-1"]
    assert split_name(0) == "from-p-1" and split_name(2) == "from-p-1:3"
    again = list(solve_series(mission, [1, 2, 3], settings, nlp=nlp,
                              known={1: res[1], 2: res[2]}))
    assert again[0] is res[1] and again[1] is res[2]
    assert _outcome(again[2]) == _outcome(res[3])


def test_ramp_zero_equals_unsmoothed_and_ramp_costs_time(paper_sweep):
    nlp, res = paper_sweep
    mission = load_mission()
    base = res[2]
    zero = solve_stpp(mission, with_overrides(mission.stpp, switches=2, starts=3, ramp=0.0),
                      nlp=nlp)
    assert zero.ramp == 0.0
    assert zero.final_time == pytest.approx(base.final_time, rel=1e-7)
    smooth = solve_stpp(mission, with_overrides(mission.stpp, switches=2, starts=3,
                                                ramp=0.5), nlp=nlp)
    assert smooth.converged and smooth.terminal_error < 1e-6
    assert smooth.final_time > base.final_time
    # continuous control: at each repeated (junction) time the control is the same
    t, u = smooth.time, smooth.control
    junction = np.nonzero(np.diff(t) == 0)[0]
    assert junction.size >= 2
    np.testing.assert_allclose(u[junction], u[junction + 1], atol=1e-12)
    t0, u0 = base.time, base.control
    j0 = np.nonzero(np.diff(t0) == 0)[0]
    assert np.abs(u0[j0] - u0[j0 + 1]).max() > 1.0               # unsmoothed: jumps


def test_cli_stpp_from_nlp_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    res = runner.invoke(cli, ["nlp", "--nodes", "100", "-q", "-o", "n.h5"])
    assert res.exit_code == 0, res.stderr
    res = runner.invoke(cli, ["stpp", "--from", "n.h5", "--switches", "2", "--starts", "2",
                              "--json", "-q"])
    assert res.exit_code == 0, res.stderr
    payload = json.loads(res.stdout)
    assert payload["output"] == "paper-stpp2.h5" and payload["switches"] == 2
    assert payload["status"] == "optimal" and payload["terminal_error"] < 1e-6
    with h5py.File(tmp_path / "paper-stpp2.h5") as fh:
        assert fh.attrs["method"] == "stpp" and fh.attrs["switches"] == 2
        assert fh.attrs["final_time"] == pytest.approx(payload["final_time"])
        assert fh["arcs/duration"].shape == (3,) and fh["arcs/thrust"].shape == (3, 6)
        assert fh["arcs/ramp"][()] == 0.0
        assert fh["trajectory/state"].shape[1] == 12
        assert fh["stpp/initial_guess/duration"].shape == (3,)
        assert sum(fh["arcs/duration"][()]) == pytest.approx(payload["final_time"])


def test_cli_stpp_rejects_an_nlp_of_another_mission(tmp_path, monkeypatch):
    from conftest import CONFIGS

    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    assert runner.invoke(cli, ["nlp", "--nodes", "20", "-q", "-o", "n.h5"]).exit_code == 0
    res = runner.invoke(cli, ["stpp", str(CONFIGS / "survey_dive_turn.yaml"), "--from",
                              "n.h5", "-p", "1"])
    assert res.exit_code == 2
    assert "another mission" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_compiled_kernel_equals_casadi_evaluation(monkeypatch):
    """The C kernel (when a compiler exists) and the CasADi call give the same numbers,
    to rounding: a compiler may fuse multiply-adds (FMA) and so round differently from
    CasADi's virtual machine, by a few units in the last place (tolerance: 1e-13 of the
    largest entry). The fallback is CasADi's own call: equal to the bit.
    """
    from auvplan.numerics import kernels

    problem = Problem.from_mission(load_mission())
    system = auv_system(problem)
    y = np.random.default_rng(5).normal(size=12 + 144 + 72)
    u = np.concatenate([[20.0, -20.0, 50.0, -5.0, 5.0, -5.0], system.parameters])
    reference = system._arc(y, u, 0.0).full().ravel()
    compiled = kernels.fast_function(system._arc)
    if kernels._compiler() is not None:  # where a compiler exists, the C kernel runs
        assert isinstance(compiled, kernels._CompiledFunction)
    scale = np.abs(reference).max()
    np.testing.assert_allclose(compiled(y, u, 0.0), reference, rtol=0, atol=1e-13 * scale)
    monkeypatch.setenv("AUVPLAN_NO_CODEGEN", "1")
    monkeypatch.setattr(kernels, "_LIBS", {})
    fallback = kernels.fast_function(system._arc)
    assert isinstance(fallback, kernels._Fallback)
    np.testing.assert_array_equal(fallback(y, u, 0.0), reference)


def test_long_kernels_are_compiled_at_O1(monkeypatch, tmp_path):
    """A generated source longer than kernels.LARGE_SOURCE is compiled with -O1 (GCC's
    register allocation on CasADi's one straight-line function takes minutes at -O2,
    for no speed: docs/performance.md, "Compiled kernels"), a shorter one with -O2; the
    -O1 kernel gives the CasADi call's numbers (1e-13 of the largest entry).
    """
    from auvplan.numerics import kernels

    if kernels._compiler() is None:
        pytest.skip("no C compiler")
    seen = []
    compile_ = kernels._compile

    def record(cmd, *args, **kwargs):
        seen.append(cmd[1])
        return compile_(cmd, *args, **kwargs)

    monkeypatch.setattr(kernels, "_compile", record)
    system = auv_system(Problem.from_mission(load_mission()))
    y = np.random.default_rng(7).normal(size=12 + 144 + 72)
    u = np.concatenate([[20.0, -20.0, 50.0, -5.0, 5.0, -5.0], system.parameters])
    reference = system._arc(y, u, 0.0).full().ravel()
    for limit, flag in ((10**9, "-O2"), (0, "-O1")):
        monkeypatch.setattr(kernels, "LARGE_SOURCE", limit)
        monkeypatch.setattr(kernels, "_LIBS", {})
        monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / flag))  # built, not reused
        compiled = kernels.fast_function(system._arc)
        assert isinstance(compiled, kernels._CompiledFunction) and seen[-1] == flag
        np.testing.assert_allclose(compiled(y, u, 0.0), reference, rtol=0,
                                   atol=1e-13 * np.abs(reference).max())
    assert seen == ["-O2", "-O1"]


def test_jobs_one_solves_the_starts_in_this_process(monkeypatch):
    from auvplan.numerics import parallel

    monkeypatch.setattr(parallel, "ProcessPoolExecutor", None)   # any pool use would fail
    assert parallel.map_forked(lambda start: start * 2, [1, 2, 3], jobs=1) == [2, 4, 6]


def test_forked_map_keeps_the_order_and_runs_in_workers():
    import os

    from auvplan.numerics import parallel

    if parallel.workers(2, 3) < 2:
        pytest.skip("no fork here")
    out = parallel.map_forked(lambda x: (x * x, os.getpid()), [3, 1, 2], jobs=2)
    assert [v for v, _ in out] == [9, 1, 4]
    assert os.getpid() not in {pid for _, pid in out}


def test_the_dop853_tableau_is_scipys():
    """auvplan.numerics.dop853_tableau holds SciPy's DOP853 coefficients (the method
    SciPy's DOP853 steps) to the last bit, so that the C stepper and SciPy's stepper
    integrate with the same method.
    """
    from scipy.integrate._ivp import dop853_coefficients as scipy_tableau

    from auvplan.numerics import dop853_tableau as ours

    for name in ("A", "C", "B", "E3", "E5", "D"):
        np.testing.assert_array_equal(getattr(ours, name),
                                      np.asarray(getattr(scipy_tableau, name), float))
    assert ours.N_STAGES == scipy_tableau.N_STAGES
    assert ours.N_STAGES_EXTENDED == scipy_tableau.N_STAGES_EXTENDED
