"""The paper's figures: 12 state panels and 6 thrust panels, several results overlaid."""
from __future__ import annotations

import numpy as np

from .config import CONTROL_NAMES, CONTROL_UNITS, STATE_NAMES, STATE_UNITS, load_mission_text

_GREEK = {"phi": r"$\phi$", "theta": r"$\theta$", "psi": r"$\psi$"}


def _label(result) -> str:
    if result.method == "nlp":
        return f"NLP N={result.nodes} (T={result.final_time:.3f} s)"
    ramp = f", ramp {result.ramp:g} s" if result.ramp else ""
    return f"STPP$_{result.switches}$ (T={result.final_time:.3f} s{ramp})"


def _control_steps(result):
    """(t, u) for a step plot: NLP intervals as steps, STPP samples as they are."""
    if result.method == "nlp":
        t = np.repeat(result.time, 2)[1:-1]
        u = np.repeat(result.control, 2, axis=0)
        return t, u
    return result.time, result.control


def plot_results(results, path, title=None):
    """Draw states and controls of one or more results and save to ``path``.

    Parameters
    ----------
    results : list of NlpResult or StppResult
        The first one's vehicle gives the thrust bounds drawn.
    path : str or Path
        PNG, PDF or SVG, by extension.

    Returns
    -------
    matplotlib.figure.Figure
        With 18 axes (12 state, 6 control).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mission = load_mission_text(results[0].mission_yaml)
    lo, hi = mission.vehicle.thrust_min, mission.vehicle.thrust_max
    fig, axes = plt.subplots(6, 3, figsize=(14, 16), sharex=True, constrained_layout=True)
    # rows 0-1: eta, rows 2-3: nu, rows 4-5: tau
    state_axes = [axes[r, c] for r in range(4) for c in range(3)]
    control_axes = [axes[r, c] for r in range(4, 6) for c in range(3)]
    for result in results:
        label = _label(result)
        for i, ax in enumerate(state_axes):
            ax.plot(result.time, result.state[:, i], label=label, lw=1.3)
        t, u = _control_steps(result)
        for j, ax in enumerate(control_axes):
            ax.plot(t, u[:, j], label=label, lw=1.3)
    for i, ax in enumerate(state_axes):
        name = _GREEK.get(STATE_NAMES[i], STATE_NAMES[i])
        ax.set_ylabel(f"{name} ({STATE_UNITS[i]})")
        ax.grid(alpha=0.3)
        for limit in mission.state_bounds[i]:     # the mission's state limits, dashed
            if np.isfinite(limit):
                ax.axhline(limit, color="k", ls="--", lw=0.8)
    for j, ax in enumerate(control_axes):
        ax.axhline(lo[j], color="k", ls="--", lw=0.8)
        ax.axhline(hi[j], color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"$\\tau_{{{CONTROL_NAMES[j]}}}$ ({CONTROL_UNITS[j]})")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8, loc="best")
    fig.suptitle(title or f"mission {mission.name}: states (rows 1-4) and thrust (rows 5-6, "
                          "bounds and state limits dashed)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return fig
