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
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from .config import load_mission_text
from .model import VehicleModel
from .problem import Problem
from .verify import fly, plan_segments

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


def refly(segments, chi0, vehicles) -> np.ndarray:
    """Fly the control segments on every vehicle; final states, shape (K, 12)."""
    return fly(VehicleModel.batch(vehicles), segments, chi0, RTOL, ATOL)


def _refly_chunk(args):
    return refly(*args)


def errors(result, vehicles, jobs: int = 1):
    """Terminal position error (m) and attitude error (max |angle|, rad) per sample."""
    problem = Problem.from_mission(load_mission_text(result.mission_yaml))
    segs = plan_segments(result)
    chi0 = result.state[0]
    if jobs > 1 and len(vehicles) > 1:
        chunks = np.array_split(np.arange(len(vehicles)), jobs)
        tasks = [(segs, chi0, [vehicles[i] for i in c]) for c in chunks if len(c)]
        with ProcessPoolExecutor(len(tasks), mp_context=mp.get_context("fork")) as pool:
            final = np.vstack(list(pool.map(_refly_chunk, tasks)))
    else:
        final = refly(segs, chi0, vehicles)
    d = final - problem.chiT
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
    mission = load_mission_text(results[0].mission_yaml)
    vehicles = sample_vehicles(mission.vehicle, samples, spread, seed)
    rows = []
    for res in results:
        pos, att = errors(res, vehicles, jobs)
        label = f"NLP N={res.nodes}" if res.method == "nlp" else f"STPP_{res.switches}"
        rows.append({"plan": label, "final_time": res.final_time, **summarise(pos, att),
                     "position": pos, "attitude": att})
    return rows


def plot(rows, path, spread):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
