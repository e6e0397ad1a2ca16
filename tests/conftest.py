import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def pickled_large_copy(result, factor, path):
    """A copy of an NLP result with a trajectory ``factor`` times longer (so that
    writing it takes a while), pickled to ``path`` for writer subprocesses."""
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
