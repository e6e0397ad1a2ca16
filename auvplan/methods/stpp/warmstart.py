"""Starting points of STPP_p from an NLP control, and their deterministic variants.

The NLP switches each thrust component at its own times; STPP switches all six
together. :func:`segment` chooses the p switching times that best represent the NLP
control: the optimal piecewise-constant approximation, in the least-squares sense, of
the bound-scaled control by p + 1 pieces (dynamic programming over the grid); the
thrust of each arc is the mean NLP thrust on its piece.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass
class StppStart:
    """A start of STPP_p: a name, the arc durations (s) and the thrust on each arc."""

    name: str
    durations: np.ndarray     # (p + 1,), s
    thrusts: np.ndarray       # (p + 1, n_u), N or N m

    def same_as(self, other: StppStart) -> bool:
        """The same name, durations and thrusts."""
        return (self.name == other.name and np.array_equal(self.durations, other.durations)
                and np.array_equal(self.thrusts, other.thrusts))


#: The NLP grid is averaged down to at most this many intervals before the DP (O(p N^2)).
MAX_DP_INTERVALS = 400


def _scaled(tau, lo, hi):
    return (2.0 * tau - (lo + hi)) / (hi - lo)


def _blocks(time, tau, limit=MAX_DP_INTERVALS):
    """Average a piecewise-constant control into at most ``limit`` blocks (the
    time-weighted mean of each block).
    """
    N = tau.shape[0]
    if N <= limit:
        return time, tau
    edges = np.unique(np.linspace(0, N, limit + 1).round().astype(int))
    dt = np.diff(time)
    # np.average's arithmetic, block by block without its argument checks (the same
    # numbers: a sum over the rows of each block, not np.add.reduceat's order)
    spans = list(zip(edges[:-1], edges[1:]))
    num = np.array([np.sum(dt[a:b, None] * tau[a:b], axis=0) for a, b in spans])
    den = np.array([np.sum(dt[a:b]) for a, b in spans])
    return time[edges], num / den[:, None]


def segment(time, tau, lo, hi, pieces: int):
    """Optimal segmentation of a control into ``pieces`` constant pieces.

    Parameters
    ----------
    time : ndarray, shape (N + 1,)
    tau : ndarray, shape (N, nu)
        Piecewise constant on the grid.
    lo, hi : ndarray, shape (nu,)
        Bounds, used to scale the components to [-1, 1] so that forces and moments
        weigh alike.
    pieces : int

    Returns
    -------
    durations : ndarray, shape (pieces,)
    thrusts : ndarray, shape (pieces, nu)
        Mean thrust on each piece.
    cost : float
        The time-weighted squared error of the scaled approximation.
    """
    return segmentations(time, tau, lo, hi, [pieces])[pieces]


def segmentations(time, tau, lo, hi, counts) -> dict:
    """:func:`segment` for several piece counts at once: one dynamic programme up to
    the largest count, whose row for j pieces is the whole programme of a call with j
    (the same numbers as one call per count, at the cost of the largest).

    Returns
    -------
    dict
        count -> (durations, thrusts, cost) as :func:`segment` returns them.
    """
    time, tau = _blocks(np.asarray(time, float), np.asarray(tau, float))
    N = tau.shape[0]
    counts = sorted({int(c) for c in counts})
    top = int(min(max(counts), N))
    w = np.diff(time)
    s = _scaled(tau, lo, hi)
    W = np.concatenate([[0.0], np.cumsum(w)])
    S1 = np.vstack([np.zeros(s.shape[1]), np.cumsum(w[:, None] * s, axis=0)])
    S2 = np.concatenate([[0.0], np.cumsum(w * np.sum(s * s, axis=1))])

    # C[a, b]: the cost of one piece over the intervals [a, b) (inf unless a < b and
    # the piece has a positive duration), all pairs at once
    ww = W[None, :] - W[:, None]
    d1 = S1[None, :, :] - S1[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        C = S2[None, :] - S2[:, None] - np.sum(d1 * d1, axis=-1) / ww
    C = np.where(ww > 0, C, np.inf)
    D = np.full((top + 1, N + 1), np.inf)
    arg = np.zeros((top + 1, N + 1), dtype=int)
    D[0, 0] = 0.0
    for j in range(1, top + 1):   # D[j, b] = min_a D[j-1, a] + C[a, b]
        total = D[j - 1][:, None] + C
        best = np.argmin(total, axis=0)
        D[j, j:] = total[best, np.arange(N + 1)][j:]
        arg[j, j:] = np.where(np.isfinite(D[j, j:]), best[j:], j - 1)
    out = {}
    for count in counts:
        pieces = int(min(count, N))
        cuts = [N]
        for j in range(pieces, 0, -1):
            cuts.append(arg[j, cuts[-1]])
        cuts = cuts[::-1]
        durations = np.array([time[b] - time[a] for a, b in zip(cuts[:-1], cuts[1:])])
        thrusts = np.array([np.average(tau[a:b], axis=0, weights=w[a:b])
                            for a, b in zip(cuts[:-1], cuts[1:])])
        out[count] = (durations, np.clip(thrusts, lo, hi), float(D[pieces, N]))
    return out


def _leg_slices(time, arcs, ends):
    """(node slice, arc slice) of every leg: ``ends`` the NLP grid's leg ends
    (:func:`auvplan.model.stability.junction_nodes`), ``arcs`` the arcs per leg.
    """
    a_arc = np.concatenate([[0], np.cumsum(arcs)]).astype(int)
    return [(slice(int(ends[l]), int(ends[l + 1]) + 1), slice(a_arc[l], a_arc[l + 1]))
            for l in range(len(arcs))]


def segment_legs(time, tau, lo, hi, arcs, ends):
    """:func:`segment` leg by leg (docs/methods.md, "Waypoints"): each leg's NLP control
    in ``arcs[l]`` pieces, concatenated.

    Returns
    -------
    durations : ndarray, shape (sum(arcs),)
    thrusts : ndarray, shape (sum(arcs), n_u)
    """
    return segment_legs_for(time, tau, lo, hi, {0: arcs}, ends)[0]


def segment_legs_for(time, tau, lo, hi, arcs_of: dict, ends) -> dict:
    """:func:`segment_legs` for several arc counts at once (key -> arcs per leg, e.g.
    one per p of a series): each leg's dynamic programme once
    (:func:`segmentations`).

    Returns
    -------
    dict
        key -> (durations, thrusts) as :func:`segment_legs` returns them.
    """
    some = next(iter(arcs_of.values()))     # the legs' node slices do not depend on it
    legs = len(some)
    tables = [segmentations(time[nodes], tau[nodes.start:nodes.stop - 1], lo, hi,
                            [arcs[l] for arcs in arcs_of.values()])
              for l, (nodes, _) in enumerate(_leg_slices(time, some, ends))]
    return {key: (np.concatenate([tables[l][arcs[l]][0] for l in range(legs)]),
                  np.vstack([tables[l][arcs[l]][1] for l in range(legs)]))
            for key, arcs in arcs_of.items()}


class NlpControl(NamedTuple):
    """An NLP's control on its grid: times (N + 1,), thrust (N, n_u), and the grid
    index of every leg's ends.
    """

    time: np.ndarray
    tau: np.ndarray
    ends: np.ndarray


def split_arcs_legs(durations, thrusts, control: NlpControl, lo, hi, arcs, count: int):
    """:func:`split_arcs` in every leg: up to ``count`` starts with one arc more per leg
    from a solution with ``arcs`` arcs per leg, the k-th splitting each leg's arc of
    rank k (a leg with fewer arcs splits its last-ranked one), as long as some leg has
    an arc of that rank; ``control`` the NLP's whose structure ranks the arcs.

    Returns
    -------
    list of (durations, thrusts)
    """
    time, tau, ends = control
    legs = [split_arcs(durations[cut], thrusts[cut], time[nodes],
                       tau[nodes.start:nodes.stop - 1], lo, hi)
            for nodes, cut in _leg_slices(time, arcs, ends)]
    ranks = min(count, max(len(leg) for leg in legs))
    return [(np.concatenate([leg[min(k, len(leg) - 1)][0] for leg in legs]),
             np.vstack([leg[min(k, len(leg) - 1)][1] for leg in legs]))
            for k in range(ranks)]


#: A thrust component whose correlation with the plan's over the horizon is below
#: this is the NLP's mirror image of the plan's (:func:`mirrored_to`).
MIRRORED = -0.5


def mirrored_to(tau, s_grid, bounds, thrusts, lo, hi) -> np.ndarray:
    """The NLP control ``tau`` (N, nu) with every component that mirrors the plan's
    reflected about the middle of its bounds.

    A mission symmetric about a plane of the vehicle (a straight transit, say) has its
    plans in mirror twins of the same T, one twin's Y, K and N the other's with the
    opposite sign; the plan of p - 1 may be the twin of the NLP's solution (measured:
    the 40 m transit's STPP_2). A split that moved its halves towards the NLP's thrust
    would then mix the two twins (that start wandered to the iteration cap), so the
    components whose time-weighted correlation between the scaled plan and NLP is
    below :data:`MIRRORED` are taken from the reflected NLP control; the others, and
    every component of a plan that is not a twin, as they are.

    Parameters
    ----------
    tau : ndarray, shape (N, nu)
    s_grid : ndarray, shape (N + 1,)
        The NLP's grid on [0, 1].
    bounds : ndarray, shape (p + 1,)
        The plan's switching times on [0, 1], 0 and 1 included.
    thrusts : ndarray, shape (p, nu)
    lo, hi : ndarray, shape (nu,)

    Returns
    -------
    ndarray, shape (N, nu)
        ``tau``, its mirrored components replaced by ``lo + hi - tau``.
    """
    tau = np.asarray(tau, float)
    mid = 0.5 * (s_grid[:-1] + s_grid[1:])
    arc = np.clip(np.searchsorted(bounds, mid, side="right") - 1, 0, len(thrusts) - 1)
    w = np.diff(s_grid)[:, None]
    a, b = _scaled(np.asarray(thrusts, float)[arc], lo, hi), _scaled(tau, lo, hi)
    norm = np.sqrt(np.sum(w * a * a, axis=0) * np.sum(w * b * b, axis=0))
    corr = np.sum(w * a * b, axis=0) / np.where(norm > 0, norm, np.inf)
    flip = corr < MIRRORED
    return np.where(flip[None, :], lo + hi - tau, tau)


def split_arcs(durations, thrusts, time, tau, lo, hi) -> list:
    """Every p-switch start from a (p-1)-switch solution with one arc split in two.

    Every arc of positive duration is a candidate, ranked by how much better its NLP
    control (on the same fraction of the time axis) is represented by two constants
    than by one, each split at the point that represents its NLP control best by two
    constants (an arc without grid intervals inside ranks last and is split in half).
    Each half's thrust is halfway between the arc's and the NLP's mean on that half
    (the start stays close to the (p-1) trajectory without a flat direction in the new
    switching time). Solving the starts of the first few ranks (docs/methods.md, "The
    splits of the previous plan") lets the new switch go where the NLP's structure
    does not point. The NLP control is first reflected in the components where the
    plan is its mirror twin (:func:`mirrored_to`).

    Returns
    -------
    list of (durations, thrusts)
        Best-ranked first; shapes (p + 1,) and (p + 1, nu). One entry (the longest arc
        split in half) when no arc has a positive duration.
    """
    durations = np.asarray(durations, float)
    T = durations.sum()
    bounds = np.concatenate([[0.0], np.cumsum(durations)]) / T
    s_grid = (np.asarray(time) - time[0]) / (time[-1] - time[0])
    tau = mirrored_to(tau, s_grid, bounds, thrusts, lo, hi)
    ranked, bare = [], []
    for i in range(len(durations)):
        if durations[i] <= 0:
            continue
        mask = (s_grid[:-1] >= bounds[i] - 1e-12) & (s_grid[1:] <= bounds[i + 1] + 1e-12)
        idx = np.nonzero(mask)[0]
        if idx.size < 2:
            bare.append((0.0, i, 0.5, np.vstack([thrusts[i], thrusts[i]])))
            continue
        sub_t = np.concatenate([time[idx], [time[idx[-1] + 1]]])
        both = segmentations(sub_t, tau[idx], lo, hi, [1, 2])
        one, (d2, t2, two) = both[1][2], both[2]
        ranked.append((one - two, i, d2[0] / d2.sum(), t2))
    # the best gain first, ties (and the bare arcs, longest first) in arc order
    ranked.sort(key=lambda c: -c[0])
    bare.sort(key=lambda c: -durations[c[1]])
    ranked += bare
    if not ranked:  # no arc of positive duration: split the longest in half
        i = int(np.argmax(durations))
        ranked = [(0.0, i, 0.5, np.vstack([thrusts[i], thrusts[i]]))]
    out = []
    for _, i, frac, t2 in ranked:
        new_d = np.concatenate([durations[:i], [durations[i] * frac,
                                                durations[i] * (1 - frac)],
                                durations[i + 1:]])
        # the halves move halfway from the arc's thrust towards the NLP's on each
        # sub-piece: identical halves leave the new switching time undetermined (a
        # flat direction that quasi-Newton steps wander along)
        halves = 0.5 * (thrusts[i][None, :] + t2)
        new_t = np.concatenate([thrusts[:i], halves, thrusts[i + 1:]], axis=0)
        out.append((new_d, np.clip(new_t, lo, hi)))
    return out


def variants(durations, thrusts, lo, hi, count: int, seed: int = 0):
    """Deterministic variants of a start: a bang-bang one, then seeded perturbations.

    Returns
    -------
    list of StppStart
    """
    rng = np.random.default_rng(seed)
    out = []
    mid, half = (hi + lo) / 2, (hi - lo) / 2
    s = (thrusts - mid) / half
    bang = np.where(np.abs(s) > 0.5, np.where(s > 0, hi, lo), thrusts)
    out.append(StppStart("bang-bang", durations.copy(), bang))
    k = 0
    while len(out) < count:
        k += 1
        d = durations * rng.uniform(0.85, 1.15, size=durations.shape)
        t = np.clip(thrusts + rng.normal(scale=0.15, size=thrusts.shape) * half, lo, hi)
        out.append(StppStart(f"perturbed-{k}", d, t))
    return out[:count]
