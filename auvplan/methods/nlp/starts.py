r"""Cold starts of the NLP: a physical estimate of the transfer time and the candidate
initial guesses compared on the first grid (docs/methods.md, "Cold starts").

The straight line between the boundary states is a poor start for most missions on
its own: it is symmetric (no roll, no pitch, no heading change), and Ipopt's
Newton steps keep a guess in the symmetric subspace when the problem is symmetric, so
optima that tilt the vehicle (crabbing to add surge and sway thrust, rolling to bring
heave thrust to bear, turning about several body axes at once) are never found from
it: with the paper's vehicle, turning 180 degrees in place ends in a slower local
optimum from the line, and moving sideways or surfacing does not converge from it;
both converge from a tilted guess (docs/validation.md, the suite).

So the first grid is solved from several deterministic candidates, all on the same
compiled model, and the converged one with the smallest T wins:

``line``
    the straight line, flown: each leg's path the cubic Hermite curve between its
    ends (at rest: the line retimed with the smoothstep 3 sigma^2 - 2 sigma^3), the
    body velocities from the kinematics (eta' = J(eta) nu) and the thrust from the
    dynamics (the least-squares tau of nu' = f_nu + G_nu tau, clipped to its bounds),
    so that the start nearly meets the dynamics (:func:`flown_line`; a line at rest
    with zero thrust shrank T to a fraction of any feasible value and then crept down
    from far above the optimum, to the iteration cap on long transits);
``tilt+++``, ``tilt+-+``, ``tilt++0``
    the line with a half-sine bump of :data:`TILT` rad added to (phi, theta, psi)
    with those signs: the bump is zero at both ends, so the boundary states hold;
``round-<k><side>``
    with keep-out zones on the straight line: the line bent in the horizontal plane
    round each such zone, every zone on the same side (``L`` left, ``R`` right) and,
    for two or three zones, each zone on its own side (:func:`obstacle_starts`);
``ride``
    in a gridded current: the line bent in the horizontal plane by the half-sine
    offset, per leg, that makes the kinematic route fastest at the vehicle's level top
    speed through the water (Zermelo's ground speed along the path's tangent,
    :func:`ride_start`), where it beats the straight line by more than 1 %;
``plan``
    a given plan (an STPP or NLP result) sampled onto the grid, when one is given.

Over a seabed every start's depth is kept above the altitude (:func:`over_seabed`).

Nothing in them depends on the mission beyond its boundary states and the time
estimate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvplan.methods.nlp import transcription as tr
from auvplan.model.stability import steady_speed
from auvplan.model.vehicle import VehicleModel
from auvplan.numerics.flight import command_at

#: Amplitude of the attitude bumps of the tilted starts, rad.
TILT = 0.5
#: Sign patterns of the bumps on (phi, theta, psi).
TILT_SIGNS = {"tilt+++": (1, 1, 1), "tilt+-+": (1, -1, 1), "tilt++0": (1, 1, 0)}


@dataclass(frozen=True)
class Start:
    """An initial guess of the first grid.

    Attributes
    ----------
    name : str
        ``line``, ``tilt+++``, ..., ``plan``.
    final_time : float
        T0, s.
    state : ndarray, shape (N + 1, n_x)
        chi_k on the grid t_k = k T0 / N (leg by leg with waypoints).
    control : ndarray, shape (N, n_u)
        tau_k on [t_k, t_k+1).
    durations : ndarray, shape (legs,), optional
        The legs' durations T0_l (default: one leg of T0).
    feasible : bool
        A flown plan: solved with :data:`auvplan.solvers.ipopt.FEASIBLE_START_OPTIONS`.
    """

    name: str
    final_time: float
    state: np.ndarray
    control: np.ndarray
    durations: np.ndarray | None = None
    feasible: bool = False

    @property
    def leg_durations(self) -> np.ndarray:
        """T_l of every leg, s."""
        return (np.array([self.final_time]) if self.durations is None
                else np.asarray(self.durations, float))


def straight_line(problem, N) -> np.ndarray:
    """The states on the straight lines from chi_0 through the waypoints to chi_T (the
    guesses of :meth:`~auvplan.model.problem.Problem.junctions`), N intervals (per leg),
    shape (N + 1, n_x). A lagged thrust is held at its start.
    """
    nodes = tr.leg_nodes(problem, N)
    ends = problem.junctions()
    parts = [ends[:1]]
    for l, n in enumerate(nodes):
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        parts.append(ends[l] + s * (ends[l + 1] - ends[l]))
    return np.vstack(parts)


def flown_line(problem, nodes, durations) -> tuple:
    """The ``line`` start of the module docstring: (states (N + 1, 12), thrust (N, n_u)).

    Parameters
    ----------
    nodes : tuple of int
        Intervals per leg.
    durations : ndarray, shape (legs,)
        The legs' durations T0_l, s.

    Each leg's eta(t) is the cubic Hermite curve between its end states with their
    own rates eta' = J(eta) nu (at rest: the straight line retimed with the smoothstep
    3 sigma^2 - 2 sigma^3); nu = J(eta)^-1 eta' on the grid, and the thrust of
    interval k the least-squares tau of nu' = f_nu(chi) + G_nu tau at its middle,
    clipped to its bounds. The model is affine in nu in its kinematics and in tau in
    its dynamics, so J and G_nu are read from it by unit perturbations (any vehicle
    model: still water, a current, thrusters). A thruster lag (more than 12 states)
    keeps :func:`straight_line` at rest with zero thrust.
    """
    line = straight_line(problem, nodes)
    n_u = len(problem.tau_min)
    t = tr.grid_times(durations, nodes)
    if problem.clock is not None:
        line[:, problem.clock] = t
    if problem.model.n_lag:
        return line, np.zeros((sum(nodes), n_u))
    F = problem.model.rhs_array
    ends = problem.junctions()
    eta = np.empty((len(t), 6))
    eta_dot = np.empty((len(t), 6))
    for l, (a, b) in enumerate(zip(tr.junction_nodes(nodes)[:-1],
                                   tr.junction_nodes(nodes)[1:])):
        T_l = t[b] - t[a]
        s = ((t[a:b + 1] - t[a]) / T_l)[:, None]
        p0, p1 = ends[l, :6], ends[l + 1, :6]
        m0, m1 = (T_l * F(end, np.zeros(n_u))[:6] for end in (ends[l], ends[l + 1]))
        eta[a:b + 1] = ((2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * m0
                        + (3 * s**2 - 2 * s**3) * p1 + (s**3 - s**2) * m1)
        eta_dot[a:b + 1] = ((6 * s**2 - 6 * s) * (p0 - p1) + (3 * s**2 - 4 * s + 1) * m0
                            + (3 * s**2 - 2 * s) * m1) / T_l
    chi = line.copy()
    chi[:, :6] = eta
    X = chi.T.copy()
    X[6:12] = 0.0
    f0, J = _affine(F, X, np.zeros((n_u, len(t))), 6 + np.arange(6), slice(0, 6))
    try:                                                          # eta' = f0 + J nu
        chi[:, 6:12] = np.linalg.solve(J, (eta_dot - f0.T)[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:    # J singular on the path (pitch at 90 degrees)
        return line, np.zeros((sum(nodes), n_u))
    for k, end in zip(tr.junction_nodes(nodes), ends):   # the given ends as they are
        chi[k, np.isfinite(end)] = end[np.isfinite(end)]
    nu_dot = np.diff(chi[:, 6:12], axis=0) / np.diff(t)[:, None]
    mid = (0.5 * (chi[:-1] + chi[1:])).T
    f_nu, G = _affine(F, mid, np.zeros((n_u, mid.shape[1])), None, slice(6, 12))
    # nu' = f_nu + G tau, tau by least squares
    tau = (np.linalg.pinv(G) @ (nu_dot - f_nu.T)[:, :, None])[:, :, 0]
    return chi, np.clip(tau, problem.tau_min, problem.tau_max)


def _affine(F, X, U, states, rows):
    """F(X, U)[rows] = f + A w at the grid's columns, for F affine in w: the states
    ``states`` of X (indices), or the controls U when ``states`` is None; A read by unit
    perturbations of w from 0 (its entries of X or U are zero).

    Returns
    -------
    f : ndarray, shape (len(rows), K)
    A : ndarray, shape (K, len(rows), len(w))
    """
    f = F(X, U)[rows]
    columns = []
    for i in (range(U.shape[0]) if states is None else states):
        if states is None:
            Xi, Ui = X, U.copy()
            Ui[i] = 1.0
        else:
            Xi, Ui = X.copy(), U
            Xi[i] = 1.0
        columns.append((F(Xi, Ui)[rows] - f).T)
    return f, np.stack(columns, axis=-1)


def leg_times(problem) -> np.ndarray:
    """:func:`time_scale` of every leg between the guesses of
    :meth:`~auvplan.model.problem.Problem.junctions`, shape (legs,), s.
    """
    if problem.legs == 1:
        return np.array([time_scale(problem)])
    ends = problem.junctions()
    return np.array([time_scale(problem.leg(a, b)) for a, b in zip(ends[:-1], ends[1:])])


def _fibonacci_sphere(n: int) -> np.ndarray:
    """n unit vectors spread evenly over the sphere (deterministic), shape (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(1.0 - z * z)
    a = math.pi * (3.0 - math.sqrt(5.0)) * k
    return np.column_stack([r * np.cos(a), r * np.sin(a), z])


def _axis_time(d, F, c1, c2, m):
    """Distance d along one axis at the steady speed of thrust F, plus the time m v / F
    to reach that speed and to lose it.
    """
    if d == 0.0 or F <= 0.0:
        return 0.0
    v = float(steady_speed(F, c1, c2))
    return d / v + m * v / F if math.isfinite(v) else 0.0


def time_scale(problem) -> float:
    """A physical estimate of the transfer time, s.

    Rotations: for each attitude angle separately, the change at the steady rate of
    full torque against the damping, plus the time to reach that rate. Translation:
    the vehicle may point any body direction b along the path, so the speed is the
    largest s with ``|d1_i| s |b_i| + |d2_i| s^2 b_i^2 <= F_i`` for the three surge,
    sway and heave thrusts (maximised over 4000 directions b), over the straight-line
    distance. The estimate is the largest of these. It ignores the time to reorient
    and the coupling, so the optimum may be longer or shorter; it sets the scale of the
    cold starts and of the first grid, whose step is checked again for the solved T.
    """
    model = problem.model
    if not isinstance(model, VehicleModel) or len(problem.chiT) != 12:
        return 1.0
    vehicle = model.vehicle
    delta = problem.chiT[:6] - problem.chi0[:6]
    c1 = np.abs(np.asarray(vehicle.damping_linear, float))
    c2 = np.abs(np.asarray(vehicle.damping_quadratic, float))
    M = np.diag(model.M)
    times = [1.0]
    lo, hi = problem.body_thrust_range
    for i in range(3, 6):
        F = hi[i] if delta[i] > 0 else -lo[i]
        if F > 0:
            times.append(_axis_time(abs(delta[i]), F, c1[i], c2[i], M[i]))
    d = float(np.linalg.norm(delta[:3]))
    if d > 0:
        b = _fibonacci_sphere(4000)
        F = np.where(b > 0, hi[:3], -lo[:3])
        # |d1_i| s |b_i| + |d2_i| s^2 b_i^2 = F_i: the steady speed of a scaled axis
        root = steady_speed(F, c1[:3] * np.abs(b), c2[:3] * b * b)
        root = np.where(np.abs(b) < 1e-12, np.inf, root)
        speed = root.min(axis=1)
        best = int(np.argmax(speed))
        v = float(speed[best])
        if math.isfinite(v) and v > 0:
            bb, FF = np.abs(b[best]), F[best]
            accel = max(M[i] * v * bb[i] / FF[i] for i in range(3) if FF[i] > 0)
            times.append(d / v + accel)
    return float(max(times))


def default_starts(problem, N, T0) -> list:
    """The deterministic candidates of the module docstring on N intervals (per leg;
    T0 the final time or the legs' durations). With waypoints the bumps are one
    half-sine per leg, zero at the waypoints.

    Returns
    -------
    list of Start
        ``line`` first; the tilted starts for a 12-state vehicle.
    """
    nodes = tr.leg_nodes(problem, N)
    durations = tr.leg_durations(T0, nodes)
    T0 = float(durations.sum())
    line = straight_line(problem, nodes)
    tau = np.zeros((sum(nodes), len(problem.tau_min)))
    if len(problem.chiT) != 12:
        return [over_seabed(problem, Start("line", T0, line, tau, durations))]
    state, control = flown_line(problem, nodes, durations)
    out = [Start("line", T0, state, control, durations)]
    bump = np.concatenate([[0.0]] + [np.sin(np.pi * np.linspace(0.0, 1.0, n + 1))[1:]
                                     for n in nodes])[:, None]
    for name, signs in TILT_SIGNS.items():
        chi = line.copy()
        chi[:, 3:6] += TILT * bump * np.asarray(signs, float)
        out.append(Start(name, T0, chi, tau, durations))
    out += obstacle_starts(problem, nodes, out) + ride_start(problem, nodes, out)
    if problem.clock is not None:   # the clock of every start: the grid's times
        t = tr.grid_times(durations, nodes)
        for s in out:
            s.state[:, problem.clock] = t
    return [over_seabed(problem, s) for s in out]


#: How far a detour passes from a zone's axis, in radii.
DETOUR = 1.6


def obstacle_starts(problem, nodes, base: list) -> list:
    """The ``round-*`` starts of the module docstring: ``base``'s first start (the
    flown line) with the position bent round the keep-out zones that the straight
    line of its leg crosses, at :data:`DETOUR` radii from their axes; velocities and
    thrust as the line's.
    """
    if not problem.keep_out or not base:
        return []
    line = base[0]
    chi = line.state
    ends = tr.junction_nodes(nodes)
    hits = []        # (zone index, leg, fraction along the leg, unit normal, offset)
    for l, (a, b) in enumerate(zip(ends[:-1], ends[1:])):
        p0, p1 = chi[a, :2], chi[b, :2]
        d = p1 - p0
        length = float(np.hypot(*d))
        if length <= 0:
            continue
        u = d / length
        n = np.array([-u[1], u[0]])          # to the left of the way, seen from above
        for k, z in enumerate(problem.keep_out):
            c = np.array([z.x, z.y]) - p0
            s = float(np.clip(c @ u / length, 0.0, 1.0))
            miss = float(c @ n)
            z_mid = 0.5 * (chi[a, 2] + chi[b, 2])
            if abs(miss) < z.radius * DETOUR and z.top <= z_mid <= z.bottom and 0 < s < 1:
                hits.append((k, l, s, n, miss))
    if not hits:
        return []
    patterns = {"L": [1.0] * len(hits), "R": [-1.0] * len(hits)}
    if 2 <= len(hits) <= 3:
        for bits in range(1, 2 ** len(hits) - 1):
            sides = [1.0 if bits >> i & 1 else -1.0 for i in range(len(hits))]
            patterns["".join("L" if x > 0 else "R" for x in sides)] = sides
    out = []
    for name, sides in patterns.items():
        state = chi.copy()
        for (k, l, s, n, miss), side in zip(hits, sides):
            a, b = ends[l], ends[l + 1]
            sigma = np.linspace(0.0, 1.0, b - a + 1)
            z = problem.keep_out[k]
            width = max(0.15, 2.5 * z.radius / max(np.hypot(*(chi[b, :2] - chi[a, :2])),
                                                   1e-9))
            bump = np.exp(-0.5 * ((sigma - s) / width) ** 2) * np.sin(np.pi * sigma)
            bump /= max(bump.max(), 1e-12)
            offset = side * DETOUR * z.radius - miss   # from the line to the detour
            state[a:b + 1, :2] += bump[:, None] * offset * n[None, :]
        out.append(Start(f"round-{name}", line.final_time, state, line.control.copy(),
                         line.durations))
    return out


#: Offsets of the ``ride`` start tried, as fractions of the leg's length.
RIDE_OFFSETS = np.linspace(-0.5, 0.5, 41)


def kinematic_time(problem, P: np.ndarray, V: float) -> float:
    """The time along a polyline of positions P (K, 3) of a vehicle swimming at V
    through the water (Zermelo: its ground speed along the tangent u is
    c.u + sqrt(V^2 - |c|^2 + (c.u)^2), c the current at the segment's middle, t = 0);
    inf where the current bars the way.
    """
    d = np.diff(P, axis=0)
    length = np.linalg.norm(d, axis=1)
    c = problem.model.current_at(0.5 * (P[1:] + P[:-1]))
    u = d / np.where(length > 0, length, 1.0)[:, None]
    cu = np.sum(c * u, axis=1)
    disc = V * V - np.sum(c * c, axis=1) + cu * cu
    speed = cu + np.sqrt(np.maximum(disc, 0.0))
    if np.any((disc < 0) | (speed <= 0)):
        return float("inf")
    return float(np.sum(length / speed))


def ride_start(problem, nodes, base: list) -> list:
    """The ``ride`` start of the module docstring, or none: the flown line's positions
    moved onto the fastest bent route of each leg and retimed along it (node k where
    the kinematic time reaches its share of the leg), its other components as the
    line's.
    """
    from auvplan.model.reach import level_speed

    model = problem.model
    if not base or not isinstance(model, VehicleModel) or model.field is None:
        return []
    V = level_speed(problem)
    line = base[0]
    state = line.state.copy()
    ends = tr.junction_nodes(nodes)
    gained = False
    s = np.linspace(0.0, 1.0, 201)
    for a, b in zip(ends[:-1], ends[1:]):
        p0, p1 = line.state[a, :3], line.state[b, :3]
        d = p1 - p0
        length = float(np.hypot(d[0], d[1]))
        if length <= 0:
            continue
        n = np.array([-d[1], d[0], 0.0]) / length
        straight = p0[None] + s[:, None] * d[None]
        bump = np.sin(np.pi * s)[:, None] * n[None]
        times = [kinematic_time(problem, straight + f * length * bump, V)
                 for f in RIDE_OFFSETS]
        best = int(np.argmin(times))
        T0 = kinematic_time(problem, straight, V)
        if not np.isfinite(times[best]) or times[best] >= 0.99 * T0:
            continue
        gained = True
        P = straight + RIDE_OFFSETS[best] * length * bump
        seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
        # retime: node k of the leg where the route's arc length reaches its share
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        share = np.linspace(0.0, 1.0, b - a + 1) * arc[-1]
        for i in range(3):
            state[a:b + 1, i] = np.interp(share, arc, P[:, i])
    if not gained:
        return []
    return [Start("ride", line.final_time, state, line.control.copy(), line.durations)]


#: How far over the seabed's altitude a start is lifted, m.
SEABED_MARGIN = 0.5


def over_seabed(problem, start: Start) -> Start:
    """The start with its depth kept :data:`SEABED_MARGIN` above the altitude over the
    seabed, z_k <= d(x_k, y_k) - A - margin (the boundary states as they are).
    """
    if problem.seabed is None:
        return start
    from auvplan.model.field import second_order

    chi = start.state.copy()
    axes = problem.seabed.axes
    depth = second_order(problem.seabed, chi[:, ["xyz".index(a) for a in axes]])[0][:, 0]
    ceiling = depth - problem.altitude - SEABED_MARGIN
    inner = slice(1, len(chi) - 1)
    chi[inner, 2] = np.minimum(chi[inner, 2], ceiling[inner])
    return Start(start.name, start.final_time, chi, start.control, start.durations,
                 start.feasible)


def plan_start(problem, plan, N) -> Start:
    """A plan (an :class:`~auvplan.methods.result.NlpResult` or
    :class:`~auvplan.methods.result.StppResult`) sampled onto N intervals (per leg) of its own
    legs' durations.

    States are interpolated at the grid times, the thrust is the plan's at the middle
    of each interval (:meth:`auvplan.methods.result.Result.segments` gives the plan's control,
    ramps included).
    """
    nodes = tr.leg_nodes(problem, N)
    legs = plan.legs
    durations = (np.array([leg.duration for leg in legs], float) if len(legs) == len(nodes)
                 else tr.leg_durations(float(plan.final_time), nodes))
    T = float(durations.sum())
    t = tr.grid_times(durations, nodes)
    nx = len(problem.chi0)
    chi = np.column_stack([np.interp(t, plan.time, plan.state[:, i])
                           for i in range(min(plan.state.shape[1], nx))])
    tau = np.clip(command_at(plan.segments(), 0.5 * (t[:-1] + t[1:])),
                  problem.tau_min, problem.tau_max)
    physical = 12 + problem.model.n_lag
    if chi.shape[1] < physical:  # a plan without the lagged thrusts: the commands stand in
        chi = np.column_stack([chi[:, :12], np.vstack([tau, tau[-1:]])])
    if problem.clock is not None:
        chi = np.column_stack([chi[:, :physical], t])   # the clock: the grid's times
    chi[0], chi[-1, :len(problem.chiT)] = problem.chi0, problem.chiT
    for w, k in zip(problem.waypoints, tr.junction_nodes(nodes)[1:-1]):
        chi[k, w.equal] = w.state[w.equal]
    return Start("plan", T, chi, tau, durations, feasible=True)
