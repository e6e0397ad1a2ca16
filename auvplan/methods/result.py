"""Result objects returned by the methods (and read back from result files)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from auvplan.solvers.status import CONVERGED

if TYPE_CHECKING:
    from auvplan.config.loader import Mission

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
        return self.status in CONVERGED

    @property
    def leg_durations(self) -> np.ndarray:
        """T_l of every leg, s (one leg: the final time)."""
        if not self.legs:
            return np.array([self.final_time])
        return np.array([leg.duration for leg in self.legs], float)

    @property
    def mission_name(self) -> str:
        return self.mission.name if self.mission is not None else ""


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

    @property
    def nodes(self) -> int:
        return int(self.control.shape[0])

    @property
    def message(self) -> str:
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

    switches: int
    durations: np.ndarray
    thrusts: np.ndarray
    ramp: float
    terminal_error: float
    starts: list
    initial_guess: dict
    ramps: np.ndarray = None
    iterations: int = 0
    terminal_multipliers: np.ndarray = None  # Ipopt's y of x(t_f) = chi_T, shape (12,)
    nlp_final_time: float = float("nan")
    diagnosis: str = ""   # why the mission cannot be flown (status infeasible), in words
    method: str = "stpp"

    @property
    def starts_converged(self) -> int:
        return sum(s.status in CONVERGED for s in self.starts)

    @property
    def switches_text(self) -> str:
        """p as written on the command line: ``3``, or ``2,3,2`` per leg."""
        return (str(self.switches) if np.ndim(self.switches) == 0
                else ",".join(map(str, self.switches)))

    @property
    def message(self) -> str:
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
