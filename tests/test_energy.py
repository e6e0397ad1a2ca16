"""Energy against time (mission keys ``objective`` and ``final_time``, docs/model.md
section 4): the power model's derivatives, energy-optimal plans of both methods against
the time-optimal plan, and the time-energy front of ``auvplan pareto``.
"""
import csv
import dataclasses

import numpy as np
import pytest
from click.testing import CliRunner

from auvplan.cli import cli
from auvplan.config.loader import Objective, load_mission, with_overrides
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.stpp.method import solve_stpp
from auvplan.model.problem import Problem, power_terms

GRID = (100, 200)


def test_power_model_derivatives_and_kink():
    """phi(u) ~ |u|^1.5 away from 0, smooth through 0; derivatives against central
    differences.
    """
    u = np.array([-7.0, -0.3, 0.0, 0.2, 12.0])
    r = np.full(5, 10.0)
    phi, d1, d2 = power_terms(u, r)
    np.testing.assert_allclose(phi[[0, 4]], np.abs(u[[0, 4]]) ** 1.5, atol=2e-3)  # e^1.5 = 1e-3
    assert phi[2] == 0.0 and np.all(phi >= 0) and np.all(np.isfinite(d2))
    h = 1e-6
    np.testing.assert_allclose(d1, (power_terms(u + h, r)[0] - power_terms(u - h, r)[0])
                               / (2 * h), rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(d2, (power_terms(u + h, r)[1] - power_terms(u - h, r)[1])
                               / (2 * h), rtol=1e-5, atol=1e-6)


@pytest.fixture(scope="module")
def fastest():
    mission = load_mission()
    return mission, solve_nlp(mission, with_overrides(mission.nlp, refine=GRID))


def at_fixed_time(mission, T):
    return dataclasses.replace(mission, objective=Objective(0.0, 1.0, (T, T)))


def test_energy_optimum_uses_less_energy_than_the_fastest_plan(fastest):
    mission, quick = fastest
    assert quick.converged and quick.energy > 0
    T = 1.3 * quick.final_time
    slow = solve_nlp(at_fixed_time(mission, T), with_overrides(mission.nlp, refine=GRID))
    assert slow.converged
    assert slow.final_time == pytest.approx(T, abs=1e-9)
    assert slow.energy < 0.9 * quick.energy
    problem = Problem.from_mission(mission)
    N = slow.control.shape[0]
    assert slow.energy == pytest.approx(problem.energy(np.full(N, T / N), slow.control),
                                        rel=1e-12)
    # STPP minimises the same criterion over its arcs, at the same T
    plan = solve_stpp(at_fixed_time(mission, T),
                      with_overrides(mission.stpp, switches=3, starts=2), nlp=slow)
    assert plan.converged, plan.message
    assert plan.final_time == pytest.approx(T, abs=1e-7)
    assert plan.energy == pytest.approx(problem.energy(plan.durations, plan.thrusts))
    fast_plan = solve_stpp(mission, with_overrides(mission.stpp, switches=3, starts=2),
                           nlp=quick)
    assert plan.energy < fast_plan.energy
    assert plan.energy >= slow.energy * (1 - 1e-3)   # the NLP bounds every plan


def test_weighted_objective_lies_between(fastest):
    """J = T + w E with a small w: T a little above T_min, E below the fastest plan's."""
    mission, quick = fastest
    mixed = dataclasses.replace(mission, objective=Objective(1.0, 2e-3))
    res = solve_nlp(mixed, with_overrides(mission.nlp, refine=GRID))
    assert res.converged
    assert quick.final_time * (1 - 1e-4) < res.final_time
    assert res.energy < quick.energy


def test_pareto_front_is_monotone(tmp_path):
    out = tmp_path / "front"
    res = CliRunner().invoke(cli, ["pareto", "--points", "3", "--max-factor", "1.4",
                                   "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    with open(out / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["point"]) for r in rows] == [0, 1, 2]
    T = [float(r["final_time"]) for r in rows]
    E = [float(r["energy"]) for r in rows]
    assert all(b >= a - 1e-9 for a, b in zip(T, T[1:]))          # more time allowed
    assert all(b <= a * (1 + 1e-6) for a, b in zip(E, E[1:]))     # no more energy
    assert E[-1] < E[0]
    assert len(list(out.glob("*.h5"))) == 3
    from auvplan.batch.pareto import ParetoPoint, write_summary

    done = [ParetoPoint(int(r["point"]), float(r["time_bound"]), t, e, r["status"], r["file"])
            for r, t, e in zip(rows, T, E)]
    line = write_summary(done, tmp_path / "again", "paper").axes[0].get_lines()[0]
    np.testing.assert_array_equal(line.get_xdata(), T)   # the front drawn is the table's
    np.testing.assert_array_equal(line.get_ydata(), E)


def test_pareto_writes_its_summary_when_point_0_fails(tmp_path, monkeypatch):
    """A front whose first point (minimum time) does not converge: summary.csv is still
    written, with that point's row and status, and the command exits 3.
    """
    import auvplan.batch.pareto as pareto

    real = pareto.solve_nlp

    def capped(mission, *args, **kw):
        from auvplan.config.loader import with_overrides

        capped_mission = dataclasses.replace(mission, nlp=with_overrides(
            mission.nlp, refine=(40,), max_iter=2, start_max_iter=2))
        return real(capped_mission, *args, **kw)

    monkeypatch.setattr(pareto, "solve_nlp", capped)
    out = tmp_path / "front"
    res = CliRunner().invoke(cli, ["pareto", "--points", "3", "-o", str(out), "-q"])
    assert res.exit_code == 3, res.output
    with open(out / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["point"], r["status"]) for r in rows] == [("0", "not_converged")]


def test_ramps_with_energy_are_refused_in_one_line(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("vehicle: paper-auv\nfinal_state: {x: 5, y: 3}\nobjective: energy\n"
                    "final_time: 16\n")
    res = CliRunner().invoke(cli, ["stpp", str(path), "--ramp", "0.3", "-o",
                                   str(tmp_path / "s.h5")])
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "stpp.ramp" in lines[0] and "energy" in lines[0]
    assert not (tmp_path / "s.h5").exists()


def test_energy_over_legs_with_the_total_time_fixed():
    """A survey with a waypoint, minimum energy, the total time fixed at 1.3 times the
    minimum (the battery-limited survey): both methods hold sum_l T_l = final_time, each
    leg its own duration, and spend less energy than the minimum-time plan.
    """
    import yaml

    from auvplan.config.loader import load_mission_text, with_overrides
    from auvplan.methods.nlp.method import solve_nlp
    from auvplan.methods.stpp.method import solve_stpp

    base = {"vehicle": "paper-auv", "name": "e", "waypoints": [{"x": 4, "y": 0, "z": 0}],
            "final_state": {"x": 4, "y": 3}, "nlp": {"nodes": 80}}
    fastest = solve_nlp(load_mission_text(yaml.safe_dump(base), "e.yaml"))
    T = round(1.3 * fastest.final_time, 2)
    mission = load_mission_text(yaml.safe_dump({**base, "objective": "energy",
                                                "final_time": T}), "e.yaml")
    nlp = solve_nlp(mission)
    assert nlp.converged and len(nlp.legs) == 2
    assert sum(leg.duration for leg in nlp.legs) == pytest.approx(T, rel=1e-9)
    assert nlp.energy < fastest.energy
    plan = solve_stpp(mission, with_overrides(mission.stpp, switches=2), nlp=nlp)
    assert plan.converged and plan.final_time == pytest.approx(T, rel=1e-9)
    assert plan.energy < fastest.energy
