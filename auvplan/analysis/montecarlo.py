"""Flying plans on vehicles that are not the model: open loop and with the tracking
feedback, side by side (docs/methods.md, "Flying the plan").

K vehicles are sampled once per seed and flown with every plan (paired samples): each
added-mass, linear-damping, quadratic-damping and inertia coefficient is multiplied by
an independent factor drawn uniformly from [1 - spread, 1 + spread] (zero coefficients
stay zero); the current is the mission's plus a uniform [-current_spread,
current_spread] m/s on each component, and a gridded current is also scaled by a factor
from [1 - s, 1 + s], s = current_spread / (its peak speed) (at most 0.5), so that its
error near the peak is of the offset's size; a thruster lag's time constants are multiplied
by a factor from [1 - lag_spread, 1 + lag_spread]. All K vehicles are flown in one
DOP853 integration through the batched vehicle model (the one physics), open loop (the
plan's command) or closed loop (:mod:`auvplan.analysis.tracking`'s saturated LQR), segment by
segment of the plan. Reported per plan and mode: the terminal position miss (m) and
attitude miss (max |angle error|, rad), the largest miss of a waypoint (a mission with
waypoints), the largest distance from the reference path (m), the fraction of time some
thruster saturates, and the energy used (J), each as
median, p90 and p99 over the vehicles.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy.integrate import solve_ivp

from auvplan.model.problem import Problem
from auvplan.model.vehicle import VehicleModel
from auvplan.numerics.flight import command_at
from auvplan.numerics.parallel import map_forked

#: DOP853 tolerances of the flights: the misses of interest are >= 1e-4 m, and a tighter
#: rtol moves them by less than 1e-6 m (docs/performance.md, "Flying the plan").
RTOL, ATOL = 1e-7, 1e-9
#: Samples of each flight (uniform in time) for the path, saturation and energy.
SAMPLES = 400
QUANTILES = {"median": 50, "p90": 90, "p99": 99}
#: A command beyond a bound by more than this fraction of the range saturates.
SATURATION = 0.01


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """How the sampled vehicles differ from the model (module docstring)."""

    spread: float = 0.2
    current_spread: float = 0.0
    lag_spread: float = 0.0
    seed: int = 0
    #: Data sets of a forecast ensemble: vehicle k flies in member k mod len (empty: the
    #: mission's own current).
    ensemble: tuple = ()


@dataclasses.dataclass(frozen=True)
class Samples:
    """The sampled vehicles and waters (module docstring).

    Attributes
    ----------
    vehicles : list of Vehicle, (K,)
    currents : ndarray, shape (K, 3)
        The constant current of each, m/s (the mission's plus the offset).
    scales : ndarray, shape (K,)
        The factor on a gridded current (ones without one).
    """

    vehicles: list
    currents: np.ndarray
    scales: np.ndarray
    members: np.ndarray | None = None   # (K,) the ensemble member of each, or None
    fields: tuple = ()                  # the members' GridData

    def chunk(self, index) -> "Samples":
        """The samples at ``index``."""
        return Samples([self.vehicles[i] for i in index], self.currents[index],
                       self.scales[index],
                       None if self.members is None else self.members[index], self.fields)


def sample(mission, samples: int, how: Perturbation, peak: float = 0.0) -> Samples:
    """The K samples of the module docstring; the same ``seed`` gives the same samples.
    ``peak``: the peak speed of a gridded current (0: none), m/s.
    """
    rng = np.random.default_rng(how.seed)
    base = mission.vehicle
    vehicles, currents = [], []
    s = min(how.current_spread / peak, 0.5) if peak > 0 else 0.0
    scales = rng.uniform(1.0 - s, 1.0 + s, size=samples) if s > 0 else np.ones(samples)
    members, fields = None, ()
    if how.ensemble:
        fields = tuple(ensemble_member(mission, path) for path in how.ensemble)
        members = np.arange(samples) % len(fields)
    for _ in range(samples):
        f = rng.uniform(1.0 - how.spread, 1.0 + how.spread, size=(3, 6))
        g = rng.uniform(1.0 - how.spread, 1.0 + how.spread, size=3)
        c = rng.uniform(-how.current_spread, how.current_spread, size=3)
        lag = rng.uniform(1.0 - how.lag_spread, 1.0 + how.lag_spread)
        vehicles.append(dataclasses.replace(
            base, added_mass=base.added_mass * f[0], damping_linear=base.damping_linear * f[1],
            damping_quadratic=base.damping_quadratic * f[2],
            inertia=base.inertia * np.sqrt(np.outer(g, g)),
            time_constant=base.time_constant * lag))
        currents.append(np.asarray(mission.current, float) + c)
    return Samples(vehicles, np.array(currents), scales, members, fields)


def ensemble_member(mission, path):
    """One member of a forecast ensemble read as the mission's current is (its
    variables, origin and start time), or a ValueError naming the file.
    """
    from auvplan.config.fields import FieldError, read_current

    grid = mission.current_field
    names = (dict(zip(("east", "north", "up"), grid.variables)) if grid is not None
             else None)
    start = (np.datetime64(mission.start_time.rstrip("Z"), "ns") if mission.start_time
             else None)
    try:
        return read_current(path, names, mission.origin, start)
    except FieldError as exc:
        raise ValueError(f"--current-ensemble: {exc}") from None


@dataclasses.dataclass
class _Flown:
    """The sampled vehicles flown along a plan's segments."""

    times: np.ndarray           # (M,) sample times, s
    states: np.ndarray          # (nx, K, M) states at them
    final: np.ndarray           # (nx, K) at the end
    at_waypoints: list          # (nx, K) where each leg but the last ends


def _fly_segments(result, problem: Problem, model: VehicleModel, K: int,
                  tracker) -> _Flown:
    """Integrate the K vehicles segment by segment (DOP853, :data:`RTOL`), the plan's
    command exact inside each, with the feedback where ``tracker`` is given.
    """
    nx = len(problem.chi0)
    segments = result.segments()
    T = float(sum(d for d, _, _ in segments))
    t_eval = np.linspace(0.0, T, SAMPLES)
    y = np.repeat(np.asarray(problem.chi0, float)[:, None], K, axis=1).ravel()
    ts, ys = [], []
    t0 = 0.0
    ends = set(int(e) for e in result.segment_leg_ends()[:-1])   # the waypoints' segments
    at_waypoints = []
    for i, (dur, ua, ub) in enumerate(segments):
        if i in ends:   # the state where a leg ends (before segment i)
            at_waypoints.append(y.reshape(nx, K).copy())
        if dur <= 0:
            continue
        ua, ub = np.asarray(ua, float), np.asarray(ub, float)

        def command(t, X, t0=t0, dur=dur, ua=ua, ub=ub):
            u = ua + (t - t0) / dur * (ub - ua)          # the plan's command, exact
            if tracker is not None:
                return tracker.command(t, X, u)
            return np.repeat(u[:, None], K, axis=1)

        def rhs(t, yy, command=command):
            X = yy.reshape(nx, K)
            return model.rhs_array(X, command(t, X)).ravel()

        inside = t_eval[(t_eval >= t0) & (t_eval < t0 + dur)]
        sol = solve_ivp(rhs, (t0, t0 + dur), y, method="DOP853", rtol=RTOL, atol=ATOL,
                        t_eval=np.append(inside, t0 + dur))
        if not sol.success:
            y = np.full_like(y, np.nan)
            break
        ts.append(sol.t[:-1])       # the segment's end is the next one's start
        ys.append(sol.y[:, :-1])
        y = sol.y[:, -1]
        t0 += dur
    tt = np.concatenate(ts) if ts else np.zeros(0)
    states = (np.concatenate(ys, axis=1) if ys else np.zeros((nx * K, 0))).reshape(nx, K, -1)
    return _Flown(tt, states, y.reshape(nx, K), at_waypoints)


def fly_batch(result, samples: Samples, tracker=None) -> dict:
    """Fly one plan on every sampled vehicle; per-vehicle outcomes.

    Parameters
    ----------
    result : NlpResult or StppResult
    samples : Samples
    tracker : Tracker, optional
        The feedback (closed loop); None: the plan's command alone (open loop).

    Returns
    -------
    dict
        ``position``, ``attitude``, ``path`` (m, rad, m; (K,) each), ``saturation``
        (fraction of the samples at which the feedback asks some thruster for more than
        :data:`SATURATION` of its range beyond a bound, (K,); 0 open loop),
        ``energy`` (J, (K,)), ``waypoint`` (the largest miss of the mission's
        waypoints, :meth:`auvplan.config.loader.Waypoint.miss`, (K,); 0 without
        waypoints) and ``paths`` ((SAMPLES, 3, K) positions over time).
    """
    problem = Problem.from_mission(result.mission)
    K = len(samples.vehicles)
    if samples.members is not None:   # each member of the ensemble flies its vehicles
        out: dict = {}
        for m in np.unique(samples.members):
            index = np.flatnonzero(samples.members == m)
            member = dataclasses.replace(result.mission, current_field=samples.fields[m])
            own = dataclasses.replace(samples.chunk(index), members=None)
            raw = fly_batch(_with_mission(result, member), own, tracker)
            for key, value in raw.items():   # the outcomes, vehicle axis last
                out.setdefault(key, np.zeros(value.shape[:-1] + (K,)))[..., index] = value
        return out
    model = VehicleModel.batch(samples.vehicles, samples.currents, problem.model.field,
                               samples.scales)
    flown = _fly_segments(result, problem, model, K, tracker)
    tt, states, final = flown.times, flown.states, flown.final
    lo = np.asarray(result.mission.vehicle.thrust_min, float)[:, None]
    hi = np.asarray(result.mission.vehicle.thrust_max, float)[:, None]
    misses = [[w.miss(X[:, k]) for k in range(K)]
              for w, X in zip(problem.waypoints, flown.at_waypoints)]
    waypoint = np.max(misses, axis=0) if misses else np.zeros(K)
    d = final[: len(problem.chiT)] - problem.chiT[:, None]
    ref = np.column_stack([np.interp(tt, result.time, result.state[:, i]) for i in range(3)])
    path = np.linalg.norm(states[:3].transpose(2, 1, 0) - ref[:, None, :], axis=2)
    planned = command_at(result.segments(), tt) if tt.size else np.zeros((0, len(lo)))
    raw = np.stack([tracker.unsaturated(t, states[:, :, k], planned[k])
                    if tracker is not None else np.repeat(planned[k][:, None], K, axis=1)
                    for k, t in enumerate(tt)]) if tt.size else np.zeros((0, len(lo), K))
    u = np.clip(raw, lo[None], hi[None])
    # with a thruster lag the thrust given is the state, the command is u
    n_lag = problem.model.n_lag
    thrust = states[12:12 + n_lag].transpose(2, 0, 1) if n_lag else u
    # a thruster saturates where the feedback asks it for more than it has: beyond a
    # bound by more than SATURATION of its range (a plan that rides a bound is at it
    # by design, and the slightest correction would count otherwise)
    tol = SATURATION * (hi - lo)[None]
    saturated = np.any((raw < lo[None] - tol) | (raw > hi[None] + tol), axis=1)
    power = problem.energy_rate(np.moveaxis(thrust, 1, 2))            # (M, K)
    energy = np.trapezoid(power, tt, axis=0) if tt.size > 1 else np.zeros(K)
    return {"position": np.linalg.norm(d[:3], axis=0), "attitude": np.abs(d[3:6]).max(axis=0),
            "path": path.max(axis=0) if tt.size else np.full(K, np.nan),
            "saturation": saturated.mean(axis=0) if tt.size else np.zeros(K),
            "energy": energy, "waypoint": waypoint, "paths": states[:3].transpose(2, 0, 1)}


def summarise(values) -> dict:
    """median, p90 and p99 of per-vehicle values (NaN, a failed flight, counts as the
    worst).
    """
    v = np.where(np.isfinite(values), values, np.inf)
    return {k: float(np.percentile(v, q)) for k, q in QUANTILES.items()}


#: The outcomes summarised per mode of a flight row.
OUTCOMES = ("position", "attitude", "path", "saturation", "energy", "waypoint")


@dataclasses.dataclass
class FlightRow:
    """One plan flown on the sampled vehicles (:func:`fly`).

    Attributes
    ----------
    plan : str
        The plan's label (``STPP_3``, ``NLP N=220``).
    final_time : float
        Its T, s.
    reference : ndarray, shape (K, 3)
        The planned positions.
    open_loop, closed_loop : dict or None
        Per outcome (:data:`OUTCOMES`) its :func:`summarise`; ``closed_loop`` None
        without a controller.
    raw : dict
        Per mode the per-vehicle outcomes of :func:`fly_batch`.
    """

    plan: str
    final_time: float
    reference: np.ndarray
    open_loop: dict | None = None
    closed_loop: dict | None = None
    raw: dict = dataclasses.field(default_factory=dict)

    def modes(self) -> dict:
        """The summaries flown, by mode (``open_loop``, then ``closed_loop``)."""
        return {m: s for m, s in (("open_loop", self.open_loop),
                                  ("closed_loop", self.closed_loop)) if s is not None}

    def to_json(self) -> dict:
        """The row as ``auvplan fly --json`` prints it."""
        return {"plan": self.plan, "final_time": self.final_time,
                "open_loop": self.open_loop, "closed_loop": self.closed_loop}


def fly(results, samples: int, how: Perturbation, controller: str = "lqr", jobs: int = 1,
        scheduler: str | None = None) -> list:
    """Fly every plan on the same sampled vehicles, open loop and (with ``controller
    == "lqr"``) closed loop.

    Returns
    -------
    list of FlightRow
        One row per plan.
    """
    from auvplan.analysis.tracking import lqr

    field = Problem.from_mission(results[0].mission).model.field
    drawn = sample(results[0].mission, samples, how,
                   0.0 if field is None else peak_speed(field))
    chunks = [c for c in np.array_split(np.arange(samples), max(1, jobs)) if len(c)]
    rows = []
    for res in results:
        tracker = res.tracker or (lqr(res) if controller == "lqr" else None)
        modes = {"open_loop": None}
        if controller == "lqr":
            modes["closed_loop"] = tracker
        row = FlightRow(res.label(), res.final_time, np.asarray(res.state, float)[:, :3])
        for mode, trk in modes.items():
            def flights(chunk, trk=trk, res=res):
                return fly_batch(res, drawn.chunk(chunk), trk)

            parts = _map(flights, chunks, jobs, scheduler)
            raw = {k: np.concatenate([p[k] for p in parts], axis=-1) for k in parts[0]}
            row.raw[mode] = raw
            setattr(row, mode, {k: summarise(raw[k]) for k in OUTCOMES})
        rows.append(row)
    return rows


def _with_mission(result, mission):
    """The result flown in another mission's water (an ensemble member): a shallow copy
    with that mission, the plan's control and reference unchanged.
    """
    import copy

    out = copy.copy(result)
    out.mission = mission
    return out


def peak_speed(field) -> float:
    """The largest speed of a gridded current over its window's nodes, m/s."""
    from auvplan.model.field import Evaluator
    from auvplan.model.ops import NUMPY

    grids = np.meshgrid(*[np.linspace(lo, hi, 25) for lo, hi in
                          zip(field.lower, field.upper)], indexing="ij")
    values, _ = Evaluator(field.structure, field.parameters.tolist())(
        {a: g.ravel() for a, g in zip(field.axes, grids)}, NUMPY)
    speed2 = sum(np.asarray(v) ** 2 for v in values if v is not None)
    return float(np.sqrt(np.max(speed2)))


def _map(fn, chunks, jobs, scheduler):
    if scheduler:
        from dask.distributed import Client

        with Client(scheduler) as client:
            return client.gather(client.map(fn, chunks, pure=False))
    return map_forked(fn, chunks, jobs)
