"""The plan as the schedule a vessel's controller runs (docs/format.md, "Schedule"):
CSV files written atomically.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from auvplan.config.loader import STATE_NAMES
from auvplan.outputs.hdf5 import write_csv


def write_schedule(path, result, rate: float, tracker=None) -> list:
    """The plan as a schedule a vessel's controller runs (docs/format.md, "Schedule"):
    one CSV row per control period 1 / rate, column ``t`` (s), one column per control
    (its mean command over the period, held until the next row), then the reference
    state x ... r at t. With ``tracker``, a second file ``<stem>-gains.csv``: ``t`` and
    K(t) row by row (``K_<control>_<state>``). Written atomically; returns the paths.
    """
    from auvplan.numerics.flight import states_at

    segments = result.segments()
    T = float(sum(d for d, _, _ in segments))
    period = 1.0 / rate
    n = int(np.ceil(T * rate - 1e-9))
    t = np.arange(n) * period
    names = result.mission.vehicle.control_names
    # the mean command over [t_k, min(t_k + 1/rate, T)): the exact integral of the plan
    edges = np.append(t, T)
    starts = np.cumsum([0.0] + [d for d, _, _ in segments])[:-1]
    mean = np.zeros((n, len(names)))
    for (d, ua, ub), s in zip(segments, starts):
        if d <= 0:
            continue
        ua, ub = np.asarray(ua, float), np.asarray(ub, float)
        lo = np.maximum(edges[:-1], s)
        hi = np.minimum(edges[1:], s + d)
        w = np.maximum(hi - lo, 0.0)
        mid = 0.5 * (lo + hi)
        mean += w[:, None] * (ua + ((mid - s) / d)[:, None] * (ub - ua))
    mean /= np.diff(edges)[:, None]
    chi0 = np.asarray(result.state[0], float)
    ref = states_at(_rhs_of(result), segments, chi0, t, samples=32, rtol=1e-10)[:, :12]
    rows = [{"t": f"{tk:.6f}", **{c: f"{v:.9g}" for c, v in zip(names, mean[k])},
             **{s: f"{v:.9g}" for s, v in zip(STATE_NAMES, ref[k])}}
            for k, tk in enumerate(t)]
    out = [write_csv(path, rows, ["t", *names, *STATE_NAMES])]
    if tracker is not None:
        nx = tracker.gains.shape[2]
        lagged = result.mission is not None and result.mission.vehicle.lagged
        states = (list(STATE_NAMES) + ([f"{c}_actual" for c in names] if lagged else [])
                  + ["t"])[:nx]
        cols = [f"K_{c}_{s}" for c in names for s in states]
        gains = np.stack([tracker.at(tk)[2] for tk in t])
        grows = [{"t": f"{tk:.6f}", **{c: f"{v:.9g}" for c, v in zip(cols, gains[k].ravel())}}
                 for k, tk in enumerate(t)]
        p = Path(path)
        out.append(write_csv(p.with_name(f"{p.stem}-gains{p.suffix}"), grows, ["t", *cols]))
    return out


def _rhs_of(result):
    """The numeric right-hand side of a result's mission (current and lag included)."""
    from auvplan.model.problem import Problem

    return Problem.from_mission(result.mission).model.rhs_array
