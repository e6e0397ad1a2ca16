"""The mission suite (configs/suite/: 12 missions, 2 vehicles; transits up to 40 m,
dives, surfacing, a 180-degree turn, moving starts and ends): the default NLP on each,
checked against STPP_p and against its own re-flight; and the sweep's cross-check of
the two methods.

Per mission: converged; the last grid inside the stability bound (h lambda <= 1.5,
docs/model.md section 6); the control flown with DOP853 within Heun's error for that
h (the flight error falls as h^2 between the last two levels, within a factor 4, and
is under the flight tolerance); T_NLP <= T_STPP_p (1 + slack) for p = 2..4, the slack
being the NLP's discretisation error (twice its Richardson estimate, docs/methods.md).
"""
from pathlib import Path

import h5py
import pytest
from conftest import CONFIGS

from auvplan.analysis.verify import verify
from auvplan.config.loader import load_mission, with_overrides
from auvplan.methods.nlp.method import solve_nlp, time_slack
from auvplan.methods.stpp.method import solve_series, solve_stpp

SUITE = sorted((CONFIGS / "suite").glob("*.yaml"))
VEHICLES = {load_mission(f).vehicle.name for f in SUITE}
#: The longest missions of the suite (scripts/suite.py times them): run with
#: ``-m slow`` (.ci/run does).
LONG = {"transit-40m", "turn-180"}
CASES = [pytest.param(p, id=p.stem, marks=[pytest.mark.slow] if p.stem in LONG else [])
         for p in SUITE]


def test_the_suite_is_varied():
    assert len(SUITE) >= 10 and VEHICLES == {"paper-auv", "survey-auv"}


@pytest.mark.parametrize("path", CASES)
def test_mission_of_the_suite(path: Path):
    mission = load_mission(path)
    nlp = solve_nlp(mission)
    assert nlp.converged, nlp.message
    assert nlp.warnings == []
    last, prev = nlp.levels[-1], nlp.levels[-2]
    assert last.step_ratio <= 0.75
    assert last.time_error <= 1e-3
    flown = verify(nlp).terminal_error
    assert flown == pytest.approx(last.flight_error, rel=1e-3, abs=1e-7)
    assert flown <= 8e-3
    assert flown <= 4 * prev.flight_error * (prev.nodes / last.nodes) ** 2
    slack = time_slack(nlp)
    # STPP_2..4 as `auvplan stpp -p 4` solves them: the continuation p = 1..4 (the same
    # plans as each `auvplan stpp -p P`, test_stpp_reliability.py)
    for plan in solve_series(mission, [1, 2, 3, 4], mission.stpp, nlp=nlp):
        p = plan.switches
        if p < 2:
            continue
        assert plan.converged, (p, plan.message)
        assert nlp.final_time <= plan.final_time * (1 + slack), (p, plan.final_time)


@pytest.mark.slow
def test_sweep_resolves_an_nlp_that_a_plan_beats(tmp_path, monkeypatch):
    """Turning 180 degrees from the straight-line start alone, the NLP ends in the
    local optimum of the first report (T = 37.0 s; measured 36.996), and STPP from that
    structure stays there too (STPP_4: 36.989, within the NLP's discretisation error); a
    plan from a good NLP flies 28.5 s. Given that plan, the sweep must notice, solve the
    NLP again from it and record what happened. (From today's STPP_5 plan, 28.508124 s,
    the re-solve with Ipopt's own barrier start, mu_init 0.1 and bound_push 1e-2,
    pushed the thrust off its bounds, wandered to T = 62 s and stopped at its iteration
    cap; as a feasible start, auvplan.solvers.ipopt.FEASIBLE_START_OPTIONS, it converges.)
    """
    import auvplan.methods.nlp.cold as method
    import auvplan.methods.stpp.method as stpp_method
    from auvplan.batch.sweep import mission_cases
    from auvplan.methods.nlp.starts import default_starts

    mission = load_mission(CONFIGS / "suite" / "turn-180.yaml")
    good = solve_nlp(mission, first_level_only=True)
    plan = solve_stpp(mission, with_overrides(mission.stpp, switches=5), nlp=good)
    assert plan.converged and plan.final_time < 29.0
    monkeypatch.setattr(method, "default_starts",
                        lambda problem, N, T0: default_starts(problem, N, T0)[:1])
    monkeypatch.setattr(stpp_method, "solve_series", lambda *args, **kw: iter([plan]))
    rows = mission_cases(mission, [5], tmp_path)
    nlp_row, stpp_row = rows
    assert nlp_row.p == "nlp" and stpp_row.p == 5
    assert nlp_row.resolved_from == "stpp5"
    assert nlp_row.first_final_time > 36.5             # the first (worse) NLP
    assert nlp_row.message.startswith("re-solved from the STPP_5 plan")
    assert nlp_row.final_time <= plan.final_time * (1 + 1e-3)
    assert stpp_row.ratio_to_nlp == pytest.approx(plan.final_time / nlp_row.final_time)
    with h5py.File(tmp_path / f"{mission.name}-nlp.h5") as fh:
        assert fh.attrs["resolved_from_plan"] == "stpp5"
        assert fh.attrs["start"] == "plan"
        assert fh.attrs["final_time"] == pytest.approx(nlp_row.final_time)
