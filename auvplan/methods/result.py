"""Result objects returned by the methods (and read back from result files)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, NamedTuple

import numpy as np

from auvplan.solvers.status import CONVERGED

if TYPE_CHECKING:
    from auvplan.config.loader import Mission

class Segment(NamedTuple):
    """One piece of a plan's command: ``duration`` s, from ``start`` to ``end``
    (n_u,), linear in between (equal ends: a constant arc or interval).
    """

    duration: float
    start: np.ndarray
    end: np.ndarray


#: Ipopt status of a level that was never solved (the mission failed a necessary
#: condition of :mod:`auvplan.model.reach` first).
NOT_SOLVED = "Not_Solved"


@dataclass
class StartOutcome:
    """How one cold start of the NLP's first grid ended.

    Attributes
    ----------
    name : str
        The candidate (:mod:`auvplan.methods.nlp.starts`): ``line``, ``tilt+++``, ``plan``, ...
    initial_time : float
        T0 of the start, s.
    status : str
    final_time : float
        T where Ipopt stopped, s.
    iterations : int
    wall_time : float
        s.
    """

    name: str
    initial_time: float
    status: str
    final_time: float
    iterations: int
    wall_time: float = 0.0


@dataclass
class StppStartOutcome:
    """How one start of STPP_p ended (written to and read from ``/stpp/starts``).

    Attributes
    ----------
    name : str
        The start (:mod:`auvplan.methods.stpp.warmstart`): ``nlp-structure``, ``from-p-1``, ...
    status : str
    ipopt_status : str
    final_time : float
        t_f where Ipopt stopped, s.
    iterations : int
    constraint_violation : float
        max |x(t_f) - chi_T| at that point.
    wall_time : float
        s.
    reason : str
        Why it ended as it did where that is not ``optimal``: stopped as dominated
        (its T above a bound), Ipopt's acceptable level, a start outside the domain.
    """

    name: str
    status: str
    ipopt_status: str
    final_time: float
    iterations: int
    constraint_violation: float
    wall_time: float
    reason: str = ""


@dataclass
class Leg:
    """One leg of a plan: from a waypoint (or the initial state) to the next (or the
    final state); written to and read from ``/legs`` (docs/format.md).

    Attributes
    ----------
    start : float
        s from the plan's start.
    duration : float
        s.
    miss : float
        How far the re-flown plan misses the leg's end: the waypoint
        (:meth:`auvplan.config.loader.Waypoint.miss`) or, for the last leg, the final state
        (max |chi - chi_T|), in the state's units.
    nodes : int
        NLP: the leg's grid intervals (0 for STPP).
    switches : int
        STPP: the leg's switching times p_l (-1 for the NLP).
    """

    start: float
    duration: float
    miss: float = float("nan")
    nodes: int = 0
    switches: int = -1


@dataclass
class LevelStats:
    """One grid level of an NLP solve (one Ipopt run, or the best of the cold starts).

    Attributes
    ----------
    nodes : int
        N, the number of grid intervals.
    status, ipopt_status : str
    iterations : int
        Ipopt iterations of the kept solve (``iterations_total``: of all starts).
    final_time : float
        T, s.
    constraint_violation : float
    times : dict
        Wall time per stage, s (``build``, ``nl_write``, ``import``, ``setup``,
        ``ipopt``, ``load``, ``total``).
    starts : list of StartOutcome
        For a cold level: every candidate start.
    winner : str
        For a cold level: the name of the start kept.
    step_ratio : float
        h |lambda_max| / 2 for the solved T (at most the margin on a stable grid; NaN
        without a vehicle model).
    time_error : float
        Richardson estimate of the relative error in T, |T_N - T_prev| / ((N /
        N_prev)^2 - 1) / T_N (NaN on the first level).
    flight_error : float
        max |chi(T) - chi_T| of the control flown with DOP853 (NaN if not measured).
    smoothing : float
        rho, s: the weight of the objective's thrust-effort term on this level
        (docs/model.md section 5; 0 on the cold level).
    smoothing_cost : float
        Its value at the solution, s (the objective is T plus this).
    """

    nodes: int
    status: str
    ipopt_status: str
    iterations: int
    final_time: float
    constraint_violation: float
    times: dict = field(default_factory=dict)
    iterations_total: int = 0
    warm_start: bool = False
    starts: list = field(default_factory=list)
    winner: str = ""
    step_ratio: float = float("nan")
    time_error: float = float("nan")
    flight_error: float = float("nan")
    smoothing: float = 0.0
    smoothing_cost: float = 0.0
    leg_nodes: tuple = ()


@dataclass
class Result:
    """What both methods return: a status, a final time and a trajectory.

    Attributes
    ----------
    status : str
        ``optimal``, ``acceptable``, ``not_converged``, ``infeasible`` or ``error``.
    final_time : float
        s; meaningful only when :attr:`converged`.
    time, state, control : ndarray
        (K,) s, (K, 12), and the thrust (its length is the method's: see the
        subclasses).
    mission : Mission
        The resolved mission the result is of (stored in the file as YAML text, read
        back once by :mod:`auvplan.outputs.hdf5`).
    wall_time : float
        s.
    options : dict
        The solver options used.
    inputs : tuple
        The input files (path, SHA-256) of the mission.
    energy : float
        E = integral of P(u) dt of the control, J (docs/model.md section 4).
    state_violation : float
        The largest violation of the mission's state limits on the method's own dense
        re-flight (0 without limits; docs/methods.md, "State limits").

    The fields after ``control`` are keyword-only, so that each method's own
    required fields follow ``control``.
    """

    status: str
    final_time: float
    time: np.ndarray
    state: np.ndarray
    control: np.ndarray
    mission: Mission | None = field(default=None, kw_only=True)
    wall_time: float = field(default=0.0, kw_only=True)
    options: dict = field(default_factory=dict, kw_only=True)
    inputs: tuple = field(default=(), kw_only=True)
    state_violation: float = field(default=0.0, kw_only=True)
    energy: float = field(default=float("nan"), kw_only=True)
    tracker: object = field(default=None, kw_only=True, repr=False)  # its feedback, if tracked
    legs: list = field(default_factory=list, kw_only=True)   # Leg, one per leg

    @property
    def converged(self) -> bool:
        """The status is ``optimal`` or ``acceptable``."""
        return self.status in CONVERGED

    @property
    def leg_durations(self) -> np.ndarray:
        """T_l of every leg, s (one leg: the final time)."""
        if not self.legs:
            return np.array([self.final_time])
        return np.array([leg.duration for leg in self.legs], float)

    def require_mission(self) -> Mission:
        """The mission the result is of (every result a method or a file gives has it)."""
        if self.mission is None:
            raise ValueError("this result holds no mission")
        return self.mission

    @property
    def mission_name(self) -> str:
        """The mission's name (empty without one)."""
        return self.mission.name if self.mission is not None else ""

    #: The heading of the legs' grid column of ``auvplan show`` (N or p).
    leg_grid_label: ClassVar[str] = ""
    #: Whether the result carries the multipliers of a discretised costate (the
    #: switching-function plot of ``auvplan plot --pmp``).
    has_costate: ClassVar[bool] = False

    def segments(self) -> list[Segment]:
        """The command as pieces linear in time, in order (their durations add up to
        T): what every re-flight, tracker and controller schedule flies.
        """
        raise NotImplementedError

    def segment_leg_ends(self) -> np.ndarray:
        """Cumulative segment counts of :meth:`segments` at the end of every leg,
        shape (legs,).
        """
        segments = self.segments()
        if len(self.legs) < 2:
            return np.array([len(segments)])
        # a leg ends at a segment boundary: the one nearest each leg's end time
        bounds = np.concatenate([[0.0], np.cumsum([s.duration for s in segments])])
        times = np.array([leg.start + leg.duration for leg in self.legs])
        return np.array([int(np.argmin(np.abs(bounds - t))) for t in times])

    def control_steps(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, u) of the command for a step plot."""
        return self.time, self.control

    def label(self) -> str:
        """A short name of the plan: ``NLP N=220``, ``STPP_3``."""
        raise NotImplementedError

    def grid_text(self) -> str:
        """The plan's discretisation in words: ``N = 220``, ``STPP_3``."""
        return self.label()

    def legend(self) -> str:
        """The plan's name in a figure's legend, with its T."""
        return f"{self.label()} (T={self.final_time:.3f} s)"

    def leg_grid(self, leg: Leg) -> int:
        """A leg's grid in ``auvplan show``'s legs table (N_l or p_l)."""
        raise NotImplementedError

    def summary(self) -> dict:
        """The method's own entries of ``auvplan show --json``."""
        return {}

    def report_lines(self) -> list[str]:
        """The method's own lines of ``auvplan show``."""
        return []


@dataclass
class NlpResult(Result):
    """The result of the discretised NLP (the common fields: :class:`Result`).

    Attributes
    ----------
    status : str
        Status of the last grid level: ``optimal``, ``acceptable``, ``not_converged``,
        ``infeasible`` or ``error``.
    final_time : float
        T, s (of the last level; meaningful only when :attr:`converged`).
    time : ndarray, shape (N + 1,)
        Grid times, s.
    state : ndarray, shape (N + 1, 12)
        chi_k = (eta, nu).
    control : ndarray, shape (N, 6)
        tau_k, constant on [t_k, t_k+1).
    costate : ndarray, shape (N, 12)
        Multipliers of the Heun defects (estimates of the costate lambda).
    levels : list of LevelStats
    solver : str
        Backend name.
    warnings : list of str
        E.g. a grid that breaks the stability bound; also in the result file.
    start : str
        The cold start that won on the first grid.
    stiffness : float
        |lambda_max| of the vehicle, 1/s (:mod:`auvplan.model.stability`).
    """

    costate: np.ndarray
    levels: list
    solver: str
    structure: dict = field(default_factory=dict)
    diagnosis: str = ""
    level_costates: dict = field(default_factory=dict)  # N -> (T, costate), in memory
    warnings: list = field(default_factory=list)
    start: str = ""
    stiffness: float = float("nan")
    method: str = "nlp"

    leg_grid_label: ClassVar[str] = "N"
    has_costate: ClassVar[bool] = True

    @property
    def nodes(self) -> int:
        """N, the grid's intervals."""
        return int(self.control.shape[0])

    def segments(self) -> list[Segment]:
        """One constant segment per grid interval."""
        return [Segment(float(d), u, u)
                for d, u in zip(np.diff(self.time), self.control, strict=True)]

    def control_steps(self) -> tuple[np.ndarray, np.ndarray]:
        """The intervals as steps."""
        return np.repeat(self.time, 2)[1:-1], np.repeat(self.control, 2, axis=0)

    def label(self) -> str:
        """See :meth:`Result.label`."""
        return f"NLP N={self.nodes}"

    def grid_text(self) -> str:
        """See :meth:`Result.grid_text`."""
        return f"N = {self.nodes}"

    def leg_grid(self, leg: Leg) -> int:
        """See :meth:`Result.leg_grid`."""
        return leg.nodes

    def summary(self) -> dict:
        """See :meth:`Result.summary`."""
        return {"nodes": self.nodes, "solver": self.solver, "start": self.start,
                "warnings": self.warnings,
                "levels": [{"nodes": lv.nodes, "status": lv.status,
                            "iterations": lv.iterations, "final_time": lv.final_time,
                            "wall_time": lv.times.get("total")} for lv in self.levels],
                "switches": {k: len(v) - 1 for k, v in self.structure.items()}}

    def report_lines(self) -> list[str]:
        """See :meth:`Result.report_lines`."""
        info = self.summary()
        lines = [f"  grid        N = {info['nodes']}, backend {info['solver']}"]
        for lv in info["levels"]:
            lines.append(f"  level N={lv['nodes']:<5} {lv['status']:<12} "
                         f"T={lv['final_time']:.6f}  {lv['iterations']} iterations  "
                         f"{lv['wall_time']:.1f} s")
        if info["start"]:
            lines.append(f"  cold start  '{info['start']}' won on the first grid")
        lines.extend(f"  warning     {w}" for w in info["warnings"])
        lines.append("  switchings per thrust: " + ", ".join(
            f"{k} {v}" for k, v in info["switches"].items()))
        return lines

    @property
    def message(self) -> str:
        """The one-line outcome the commands print."""
        last = self.levels[-1] if self.levels else None
        if self.converged:
            start = f", start {self.start}" if self.start else ""
            return f"T = {self.final_time:.6f} s ({self.status}, N = {self.nodes}{start})"
        if last is not None and last.ipopt_status == NOT_SOLVED:
            return f"the mission is {self.status}, no solve was needed: {self.diagnosis}"
        where = f" at N = {last.nodes} (Ipopt: {last.ipopt_status})" if last else ""
        why = f"; {self.diagnosis}" if self.diagnosis else ""
        return f"the NLP did not converge{where}: status {self.status}{why}"


@dataclass
class StppResult(Result):
    """The result of STPP_p (the common fields: :class:`Result`).

    Attributes
    ----------
    status : str
        Of the best start: ``optimal``, ``acceptable``, ``not_converged``,
        ``infeasible`` or ``error``.
    final_time : float
        t_f = sum(durations) + p ramp, s.
    switches : int or tuple of int
        p (of every leg), or p_l per leg.
    durations : ndarray, shape (p + 1,)
        Durations of the constant arcs, s.
    thrusts : ndarray, shape (p + 1, 6)
        Thrust on each arc, N and N m.
    ramp : float
        Duration of each junction ramp, s (0: jumps).
    ramps : ndarray, shape (p + 1,), or None
        With rate-limited thrusters: the ramp from the initial thrust to the first
        arc's, then each junction's, s (each the change over the rate); None otherwise.
    terminal_error : float
        max |chi(t_f) - chi_T| of an independent re-integration of the plan (DOP853,
        state only).
    time, state, control : ndarray
        The re-integrated trajectory: (K,), (K, 12), (K, 6).
    starts : list of StppStartOutcome
        Every start's outcome.
    initial_guess : dict
        ``durations`` and ``thrusts`` of the start that won.
    nlp_final_time : float
        T of the NLP whose structure seeded the starts (the bound), NaN if none.
    """

    switches: int | tuple[int, ...]
    durations: np.ndarray
    thrusts: np.ndarray
    ramp: float
    terminal_error: float
    starts: list
    initial_guess: dict
    ramps: np.ndarray | None = None
    iterations: int = 0
    terminal_multipliers: np.ndarray | None = None  # Ipopt's y of x(t_f) = chi_T, shape (12,)
    nlp_final_time: float = float("nan")
    diagnosis: str = ""   # why the mission cannot be flown (status infeasible), in words
    method: str = "stpp"

    leg_grid_label: ClassVar[str] = "p"

    @property
    def starts_converged(self) -> int:
        """How many starts converged."""
        return sum(s.status in CONVERGED for s in self.starts)

    def segments(self) -> list[Segment]:
        """The constant arcs, with the ramps between them (from the initial thrust
        first, for rate-limited thrusters).
        """
        segs = []
        n = len(self.durations)
        if self.ramps is not None:  # rate-limited: from the initial thrust, then each junction
            u0 = np.asarray(self.require_mission().initial_thrust, float)
            segs.append(Segment(float(self.ramps[0]), u0, self.thrusts[0]))
            junction = self.ramps[1:]
        else:
            junction = np.full(max(n - 1, 0), self.ramp) if self.ramp > 0 else np.zeros(0)
        for i in range(n):
            segs.append(Segment(float(self.durations[i]), self.thrusts[i], self.thrusts[i]))
            if len(junction) and i < n - 1:
                segs.append(Segment(float(junction[i]), self.thrusts[i], self.thrusts[i + 1]))
        return segs

    def label(self) -> str:
        """See :meth:`Result.label`."""
        return f"STPP_{self.switches_text}"

    def legend(self) -> str:
        """See :meth:`Result.legend`."""
        ramp = f", ramp {self.ramp:g} s" if self.ramp else ""
        return f"STPP$_{{{self.switches_text}}}$ (T={self.final_time:.3f} s{ramp})"

    def leg_grid(self, leg: Leg) -> int:
        """See :meth:`Result.leg_grid`."""
        return leg.switches

    def summary(self) -> dict:
        """See :meth:`Result.summary`."""
        controls = (list(self.mission.vehicle.control_names) if self.mission is not None
                    else [f"u{j}" for j in range(self.thrusts.shape[-1])])
        return {"switches": (self.switches if isinstance(self.switches, int)
                             else list(self.switches)),
                "ramp": self.ramp, "terminal_error": self.terminal_error,
                "nlp_final_time": self.nlp_final_time,
                "arcs": [{"duration": float(d), "thrust": [float(x) for x in t]}
                         for d, t in zip(self.durations, self.thrusts, strict=True)],
                "controls": controls, "starts_converged": self.starts_converged,
                "starts": len(self.starts)}

    def report_lines(self) -> list[str]:
        """See :meth:`Result.report_lines`."""
        info = self.summary()
        lines = [f"  switches    p = {self.switches_text}, ramp {info['ramp']:g} s, "
                 f"terminal error {info['terminal_error']:.1e}",
                 f"  starts      {info['starts_converged']}/{info['starts']} converged",
                 "  arc  duration (s) " + " ".join(f"{c:>6}" for c in info["controls"])]
        for i, arc in enumerate(info["arcs"]):
            lines.append(f"  {i:<4} {arc['duration']:10.4f}  " + " ".join(
                f"{x:6.2f}" for x in arc["thrust"]))
        return lines

    @property
    def switches_text(self) -> str:
        """p as written on the command line: ``3``, or ``2,3,2`` per leg."""
        if np.ndim(self.switches) == 0:
            return str(self.switches)
        return ",".join(str(q) for q in np.atleast_1d(self.switches))

    @property
    def message(self) -> str:
        """The one-line outcome the commands print."""
        if self.converged:
            gap = ""
            if np.isfinite(self.nlp_final_time):
                gap = f", {100 * (self.final_time / self.nlp_final_time - 1):+.2f} % vs NLP"
            return (f"T = {self.final_time:.6f} s ({self.status}, p = {self.switches_text}"
                    f"{gap}, {self.starts_converged}/{len(self.starts)} starts converged, "
                    f"terminal error {self.terminal_error:.1e})")
        if self.status == "infeasible" and self.diagnosis:
            return f"the mission is infeasible, STPP_{self.switches_text} was not tried: " \
                   f"{self.diagnosis}"
        if any(s.status in CONVERGED for s in self.starts):
            return (f"STPP_{self.switches_text} breaks the state limits between its path "
                    f"samples by {self.state_violation:.2e} (raise stpp.path_samples)")
        return (f"STPP_{self.switches_text} did not converge from any of {len(self.starts)} "
                f"starts: status {self.status}")
