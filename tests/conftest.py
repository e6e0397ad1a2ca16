import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
sys.path.insert(0, str(Path(__file__).resolve().parent))

#: The test files that solve the most missions, first: with ``-n 2 --dist loadfile``
#: each file runs whole in one worker, in the order collected, so the long files go
#: out first and the short ones fill in at the end (longest first: both workers end
#: together). The other files follow in their usual order.
HEAVY_FIRST = ("test_suite.py", "test_waypoints.py", "test_outputs.py", "test_stpp.py",
               "test_bluerov2.py", "test_nlp.py", "test_rates.py", "test_lag.py",
               "test_flying.py", "test_stpp_reliability.py", "test_current.py",
               "test_backends.py", "test_thrusters.py", "test_structure.py", "test_ipopt.py",
               "test_energy.py", "test_limits.py", "test_parallel.py", "test_pmp_robust.py",
               "test_grid.py", "test_reliability.py", "test_docs.py")


def pytest_collection_modifyitems(session, config, items):
    """Order the files as :data:`HEAVY_FIRST` says (a stable sort: the tests of a
    file keep their order).
    """
    rank = {name: k for k, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


@pytest.fixture(scope="session")
def paper_nlp100():
    """The paper mission's NLP on N = 100 (default starts), solved once per session:
    (mission, NlpResult). Reference T = 12.4552 s (docs/model.md section 5).
    """
    from auvplan.config.loader import load_mission, with_overrides
    from auvplan.methods.nlp.method import solve_nlp

    mission = load_mission()
    return mission, solve_nlp(mission, with_overrides(mission.nlp, refine=(100,)))


def pickled_large_copy(result, factor, path):
    """A copy of an NLP result with a trajectory ``factor`` times longer (so that
    writing it takes a while), pickled to ``path`` for writer subprocesses.
    """
    import dataclasses
    import pickle

    import numpy as np

    state = np.repeat(result.state, factor, axis=0)
    big = dataclasses.replace(result, state=state,
                              time=np.linspace(0, result.final_time, state.shape[0]),
                              control=np.repeat(result.control, factor, axis=0)[
                                  : state.shape[0] - 1])
    path.write_bytes(pickle.dumps(big))
    return big
