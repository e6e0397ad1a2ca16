"""The time-energy front of a mission (``auvplan pareto``; docs/methods.md, "Energy").

Point 0 is the time-optimal NLP (T_min, and the energy E its control uses); points
1..K-1 minimise the energy E = integral of P(u) dt (docs/model.md section 4) with the
final time bounded, T <= T_k = T_min (1 + (factor - 1) k / (K - 1)), each by the
default NLP command (automatic grids, cold starts). A bound rather than a fixed T: a
vehicle that must hold itself against its net buoyancy spends energy every second, so
past the energy optimum a longer fixed T costs more, and such points are dominated;
with the bound every point is on the front (more time allowed, no more energy). A result
file per point,
``summary.csv`` (point, time bound, final time, energy, status, file) and
``pareto.png``.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from auvplan.config.loader import Mission, Objective
from auvplan.methods.nlp.method import solve_nlp
from auvplan.methods.result import CONVERGED
from auvplan.outputs.hdf5 import write_nlp

COLUMNS = ["point", "time_bound", "final_time", "energy", "status", "file"]


@dataclasses.dataclass
class ParetoPoint:
    """One point of the front: its index, the bound on T (s), the NLP's T (s) and
    energy (J), its status and result file.
    """

    point: int
    time_bound: float
    final_time: float
    energy: float
    status: str
    file: str

    @classmethod
    def of(cls, point: int, bound: float, result, path) -> ParetoPoint:
        """The point of an NLP result written to ``path``."""
        return cls(point, bound, result.final_time, result.energy, result.status,
                   str(path))


def front(mission: Mission, points: int, factor: float, outdir, progress=None) -> list:
    """Solve the front and write its files.

    Parameters
    ----------
    mission : Mission
        Its objective is replaced (time for point 0, energy at fixed T for the rest).
    points : int
        K >= 2.
    factor : float
        The last point's T over T_min (> 1).
    outdir : path

    Returns
    -------
    list of ParetoPoint
    """
    say = progress or (lambda msg: None)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    rows = []
    try:  # summary.csv is written whatever happens: a point that failed is a row
        fastest = dataclasses.replace(mission, objective=Objective())
        say("point 0: the time-optimal NLP")
        result = solve_nlp(fastest)
        path = write_nlp(outdir / f"{mission.name}-point0.h5", result)
        rows.append(ParetoPoint.of(0, result.final_time, result, path))
        if result.status not in CONVERGED:
            say(f"point 0 did not converge ({result.status}): no front without T_min")
            return rows
        T_min = result.final_time
        for k in range(1, points):
            T = T_min * (1.0 + (factor - 1.0) * k / (points - 1))
            say(f"point {k}: minimum energy with T <= {T:.4f} s")
            at_T = dataclasses.replace(mission, objective=Objective(0.0, 1.0,
                                                                    (-float("inf"), T)))
            result = solve_nlp(at_T)
            path = write_nlp(outdir / f"{mission.name}-point{k}.h5", result)
            rows.append(ParetoPoint.of(k, T, result, path))
        return rows
    finally:
        write_summary(rows, outdir, mission.name)


def write_summary(rows, outdir, name: str):
    """``summary.csv`` and ``pareto.png`` (energy against final time)."""
    from auvplan.outputs.hdf5 import write_csv
    from auvplan.outputs.plots import summary_axes

    outdir = Path(outdir)
    write_csv(outdir / "summary.csv", [dataclasses.asdict(r) for r in rows], COLUMNS)
    ok = [r for r in rows if r.status in CONVERGED]
    fig, ax = summary_axes()
    ax.plot([r.final_time for r in ok], [r.energy for r in ok], "o-")
    ax.set_xlabel("final time T (s)")
    ax.set_ylabel("energy E (J)")
    ax.set_title(f"{name}: time-energy front (point 0: minimum time)")
    ax.grid(alpha=0.3)
    fig.savefig(outdir / "pareto.png", dpi=110)
    return fig
