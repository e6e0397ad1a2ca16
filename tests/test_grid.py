"""Grids from the vehicle: the fastest mode, Heun's stability bound, the automatic
levels, warnings for explicit grids, and the reachability check before a solve.

References: docs/model.md section 6 (Heun's bound h lambda <= 2; the paper vehicle's
rates), docs/methods.md ("Grids", "Missions that cannot be flown").
"""
import json
import math

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from auvplan.cli import cli
from auvplan.config.loader import load_mission, load_mission_text
from auvplan.model.problem import Problem
from auvplan.model.reach import energy_bound, kinetic_energy, unreachable
from auvplan.model.stability import HEUN_BOUND, stiffness
from auvplan.numerics.flight import fly

#: The paper's optimum, N = 4000 (docs/model.md section 4); our own N = 4000 chain
#: gives 12.441129.
PAPER_T_FINEST = 12.441


def paper_problem():
    return Problem.from_mission(load_mission())


def test_fastest_mode_of_the_paper_vehicle_by_hand():
    """Roll: I_x = 6.8 kg m^2 (no rotational added mass), K_p = -50, K_pp = -100;
    at rest lambda = 50 / 6.8; at the steady roll rate of 5 N m,
    s = (-50 + sqrt(50^2 + 4 * 100 * 5)) / 200, lambda = (50 + 2 * 100 s) / 6.8.
    The rigid-body coupling through z_G = 5.64e-4 m moves it by less than 1e-4.
    """
    s = stiffness(paper_problem())
    assert s.rate_at_rest == pytest.approx(50 / 6.8, rel=1e-4)
    sp = (-50 + math.sqrt(50 ** 2 + 4 * 100 * 5)) / 200
    assert s.speeds[3] == pytest.approx(sp, rel=1e-12)
    assert s.rate == pytest.approx((50 + 2 * 100 * sp) / 6.8, rel=1e-4)


def _heun_growth(problem, h, steps=100):
    """|p| after ``steps`` Heun steps of the unforced vehicle from a tiny roll rate."""
    chi = np.zeros(12)
    chi[9] = 1e-7
    F = problem.model.rhs_array
    zero = np.zeros(6)
    for _ in range(steps):
        k1 = F(chi, zero)
        chi = chi + h / 2 * (k1 + F(chi + h * k1, zero))
    return abs(chi[9]) / 1e-7


def test_heun_on_the_vehicle_grows_beyond_the_bound_and_decays_inside_it():
    """The bound computed from the model is the one Heun's scheme has on the model:
    the roll mode at rest decays for h lambda = 1.9 and grows for 2.1.
    """
    problem = paper_problem()
    lam = stiffness(problem).rate_at_rest
    assert _heun_growth(problem, 1.9 / lam) < 1e-2   # what is left: slow coupled modes
    assert _heun_growth(problem, 2.1 / lam) > 1e3


def test_step_ratio_and_min_nodes_agree():
    s = stiffness(paper_problem())
    N = s.min_nodes(12.44, margin=0.75)
    assert s.step_ratio(12.44, N) <= 0.75 < s.step_ratio(12.44, N - 1)
    assert s.max_step(1.0) == pytest.approx(HEUN_BOUND / s.rate)


@pytest.fixture(scope="module")
def paper_auto(tmp_path_factory):
    """The flagship example: ``auvplan nlp`` with no grid option, then ``verify``."""
    out = tmp_path_factory.mktemp("auto") / "paper-nlp.h5"
    runner = CliRunner()
    res = runner.invoke(cli, ["nlp", "-o", str(out), "--json", "-q"])
    ver = runner.invoke(cli, ["verify", str(out), "--json"])
    return res, ver, out


def test_default_grid_is_stable_accurate_and_verifies(paper_auto):
    res, ver, out = paper_auto
    assert res.exit_code == 0, res.stderr
    payload = json.loads(res.stdout)
    assert payload["warnings"] == []
    assert payload["final_time"] == pytest.approx(PAPER_T_FINEST, rel=5e-3)
    assert payload["levels"] == sorted(payload["levels"]) and len(payload["levels"]) >= 2
    with h5py.File(out) as fh:
        levels = fh["nlp/levels"][()]
        last = levels[-1]
        assert last["step_ratio"] <= 0.75                # h lambda <= 1.5 for solved T
        assert last["time_error"] <= 1e-3                # the default accuracy
        assert last["flight_error"] <= 8e-3
        assert fh.attrs["start"] in [s["name"].decode() for s in fh["nlp/starts"][()]]
        assert fh.attrs["stiffness"] == pytest.approx(stiffness(paper_problem()).rate)
    assert ver.exit_code == 0, ver.stdout + ver.stderr     # verify's own default, 1e-2
    assert json.loads(ver.stdout)["ok"]


def test_explicit_grid_that_breaks_the_bound_warns_and_records(tmp_path):
    out = tmp_path / "coarse.h5"
    res = CliRunner().invoke(cli, ["nlp", "--nodes", "30", "-o", str(out), "-q", "--json"])
    assert res.exit_code == 0
    warnings = [line for line in res.stderr.splitlines() if "stability bound" in line]
    assert warnings and all(w.startswith("auvplan: warning: N = 30 breaks") for w in warnings)
    with h5py.File(out) as fh:
        stored = [w.decode() if isinstance(w, bytes) else str(w) for w in fh.attrs["warnings"]]
    assert any("N = 30 breaks Heun's stability bound" in w for w in stored)
    assert json.loads(res.stdout)["warnings"] == stored


def test_energy_bound_holds_for_flown_full_thrust():
    """Full thrust of every sign pattern on the translations and rotations, flown for
    60 s from rest (steady state reached): the kinetic energy stays under the bound.
    """
    problem = paper_problem()
    bound = energy_bound(problem)
    rng = np.random.default_rng(3)
    for _ in range(6):
        tau = np.where(rng.random(6) < 0.5, problem.tau_min, problem.tau_max)
        chi = fly(problem.model, [(60.0, tau, tau)], problem.chi0, rtol=1e-8, atol=1e-10)
        assert kinetic_energy(problem, chi) <= bound


def test_unreachable_final_speed_is_infeasible_at_once(tmp_path):
    """1.5 m/s of surge at the end: four times the steady speed at full surge thrust
    (0.37 m/s); reported before any solve, one line, exit 3, marked in the file.
    """
    mission = tmp_path / "fast.yaml"
    mission.write_text("vehicle: paper-auv\nfinal_state: {x: 5, u: 1.5}\n")
    out = tmp_path / "fast.h5"
    res = CliRunner().invoke(cli, ["nlp", str(mission), "-o", str(out), "--json", "-q"])
    assert res.exit_code == 3
    payload = json.loads(res.stdout)
    assert payload["status"] == "infeasible" and payload["final_time"] is None
    with h5py.File(out) as fh:
        assert fh.attrs["status"] == "infeasible" and "trajectory" not in fh
        assert "kinetic energy" in fh.attrs["diagnosis"]


def test_reachable_moving_end_passes_the_check():
    m = load_mission_text("vehicle: paper-auv\nfinal_state: {x: 5, u: 0.3}\n")
    assert unreachable(Problem.from_mission(m)) == ""


def _level(nodes, T, *, time_error, flight_error, step_ratio=0.3):
    from auvplan.methods.result import LevelStats

    stats = LevelStats(nodes=sum(nodes), status="optimal", ipopt_status="Solve_Succeeded",
                       iterations=10, final_time=T, constraint_violation=0.0)
    stats.leg_nodes, stats.time_error = tuple(nodes), time_error
    stats.flight_error, stats.step_ratio = flight_error, step_ratio
    return stats


def test_the_automatic_refinement_policy_checks_the_error_then_gives_the_next_grid():
    """The policy's contract (auvplan/methods/nlp/refinement.py; docs/methods.md,
    "Grids"): done where the level is stable, T's estimated error within ``accuracy``
    and the flight within ``flight_tolerance``; else N doubles, or grows by
    1.1 sqrt(e / tol) (Heun's error goes as h^2) within [REFINE_FACTOR, MAX_FACTOR],
    rounded to tens; and a next grid above ``max_nodes`` ends the chain with a
    warning. A fixed schedule gives its grids in turn.
    """
    from auvplan.config.settings import NlpSettings
    from auvplan.methods.nlp.refinement import MAX_FACTOR, AutomaticRefinement, FixedSchedule
    from auvplan.model.stability import Stiffness

    settings = NlpSettings(accuracy=1e-4, flight_tolerance=1e-3, max_nodes=2000)
    stiff = Stiffness(rate=1.0, rate_at_rest=1.0, speeds=np.ones(6))
    said = []

    def warn(message):   # as the method's: an empty message is no warning
        if message:
            said.append(message)

    policy = AutomaticRefinement(settings, stiff, warn)
    T = np.array([10.0])
    done = _level((200,), 10.0, time_error=5e-5, flight_error=5e-4)
    assert policy.next_grid([done], T) is None
    assert policy.next_grid([_level((200,), 10.0, time_error=1e-3, flight_error=5e-4)],
                            T) == (400,)
    # e / tol = 9: 1.1 * 3 = 3.3 times N = 200 -> 660
    assert policy.next_grid([_level((200,), 10.0, time_error=5e-5, flight_error=9e-3)],
                            T) == (660,)
    # far off: at most MAX_FACTOR
    assert policy.next_grid([_level((200,), 10.0, time_error=5e-5, flight_error=1.0)],
                            T) == (200 * MAX_FACTOR,)
    assert said == []
    assert policy.next_grid([_level((1500,), 10.0, time_error=1e-3, flight_error=0.0)],
                            T) is None
    assert len(said) == 1 and "max_nodes 2000" in said[0]
    fixed = FixedSchedule(NlpSettings(refine=(100, 300)), None, warn)
    assert fixed.first_grid(T, None) == (100,) and not fixed.polish_first
    assert fixed.next_grid([_level((100,), 10.0, time_error=1.0, flight_error=1.0)],
                           T) == (300,)
    assert fixed.next_grid([_level((100,), 10.0, time_error=1.0, flight_error=1.0)] * 2,
                           T) is None
