import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
sys.path.insert(0, str(Path(__file__).resolve().parent))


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
