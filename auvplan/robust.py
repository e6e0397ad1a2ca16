"""Robustness of an open-loop plan to the poorly known hydrodynamic coefficients.

The paper's Remark 4.1: damping and added-mass coefficients are known only roughly.
K vehicles are sampled by multiplying each added-mass, linear-damping and
quadratic-damping coefficient by an independent factor drawn uniformly from
[1 - spread, 1 + spread] (zero coefficients stay zero; mass, inertia, gravity and
buoyancy are kept). The plan's thrust history is flown open loop on every sample with
DOP853 — all samples in one integration, through the batched vehicle model — and the
terminal errors are summarised. The same seed gives the same samples, so plans are
compared on identical vehicles (paired).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .flight import fly, plan_segments
from .model import VehicleModel
from .parallel import map_forked
from .problem import Problem

#: DOP853 tolerances of the re-flights (errors of interest are >= 1e-6).
RTOL, ATOL = 1e-10, 1e-11


def sample_vehicles(vehicle, samples: int, spread: float, seed: int = 0):
    """K vehicles with perturbed added mass and damping (see module docstring)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(samples):
        f = rng.uniform(1.0 - spread, 1.0 + spread, size=(3, 6))
        out.append(dataclasses.replace(
            vehicle, added_mass=vehicle.added_mass * f[0],
            damping_linear=vehicle.damping_linear * f[1],
            damping_quadratic=vehicle.damping_quadratic * f[2]))
    return out


def refly(segments, chi0, vehicles, current=None) -> np.ndarray:
    """Fly the control segments on every vehicle (in the mission's current, m/s);
    final states, shape (K, 12)."""
    return fly(VehicleModel.batch(vehicles, current), segments, chi0, RTOL, ATOL)


def errors(result, vehicles, jobs: int = 1):
    """Terminal position error (m) and attitude error (max |angle|, rad) per sample."""
    problem = Problem.from_mission(result.mission)
    segs = plan_segments(result)
    chi0 = result.state[0]
    chunks = [c for c in np.array_split(np.arange(len(vehicles)), max(1, jobs)) if len(c)]
    current = result.mission.current
    final = np.vstack(map_forked(lambda c: refly(segs, chi0, [vehicles[i] for i in c],
                                                 current), chunks, jobs))
    d = final[:, :len(problem.chiT)] - problem.chiT
    return np.linalg.norm(d[:, :3], axis=1), np.max(np.abs(d[:, 3:6]), axis=1)


def summarise(position, attitude) -> dict:
    q = lambda a, p: float(np.nanpercentile(a, p))
    return {"position_median": q(position, 50), "position_p90": q(position, 90),
            "position_p99": q(position, 99), "attitude_median": q(attitude, 50),
            "attitude_p90": q(attitude, 90), "attitude_p99": q(attitude, 99),
            "failed": int(np.sum(~np.isfinite(position)))}


def robustness(results, samples: int, spread: float, seed: int = 0, jobs: int = 1):
    """Paired robustness table of several plans of the same mission.

    Returns
    -------
    list of dict
        One row per plan: label, final time, and :func:`summarise` of its errors; the
        raw errors under ``position`` and ``attitude``.
    """
    mission = results[0].mission
    vehicles = sample_vehicles(mission.vehicle, samples, spread, seed)
    rows = []
    for res in results:
        pos, att = errors(res, vehicles, jobs)
        label = f"NLP N={res.nodes}" if res.method == "nlp" else f"STPP_{res.switches}"
        rows.append({"plan": label, "final_time": res.final_time, **summarise(pos, att),
                     "position": pos, "attitude": att})
    return rows


def plot(rows, path, spread):
    """Box plots of the terminal errors of every plan; returns the Figure (saved to
    ``path`` unless it is None)."""
    from .plots import figure

    fig = figure(figsize=(11, 4))
    axes = fig.subplots(1, 2)
    labels = [r["plan"] for r in rows]
    axes[0].boxplot([r["position"] for r in rows], whis=(1, 99), showfliers=False)
    axes[1].boxplot([r["attitude"] for r in rows], whis=(1, 99), showfliers=False)
    for ax, what in zip(axes, ("terminal position error (m)", "terminal attitude error (rad)")):
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20)
        ax.set_ylabel(what)
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    fig.suptitle(f"open-loop plans on vehicles with damping and added mass within "
                 f"±{100 * spread:g} % (whiskers: 1st-99th percentile)")
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
