"""Legs: the waypoint and leg bookkeeping of both methods, in one place.

A mission through waypoints has ``legs = len(waypoints) + 1`` legs (docs/methods.md,
"Waypoints"). The NLP gives each leg its own grid of N_l intervals; STPP_p gives each
leg p_l switching times, so p_l + 1 constant arcs. The functions here turn those
counts into indices: where each leg starts and ends on a grid, which leg an interval
belongs to, how N is shared among legs.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from auvplan.config.errors import ConfigError
from auvplan.model.problem import Problem

#: Switch counts of STPP: one for every leg, or one per leg.
Switches = int | tuple[int, ...]
#: Grid intervals of the NLP, one count per leg.
Nodes = tuple[int, ...]


def leg_of_interval(nodes: Sequence[int]) -> np.ndarray:
    """The leg of every interval of a grid of legs with ``nodes`` intervals each, shape
    (sum(nodes),).
    """
    return np.repeat(np.arange(len(nodes)), nodes)


def junction_nodes(nodes: Sequence[int]) -> np.ndarray:
    """The grid index of every leg's ends, shape (legs + 1,): 0, N_0, N_0 + N_1, ..., N."""
    return np.concatenate([[0], np.cumsum(nodes)]).astype(int)


def leg_nodes(problem: Problem, N: int | Sequence[int]) -> tuple[int, ...]:
    """N as one interval count per leg: an int for a one-leg problem, or a sequence of
    ``problem.legs`` counts.
    """
    legs = problem.legs
    nodes = tuple(int(n) for n in np.atleast_1d(N))
    if len(nodes) != legs:
        raise ValueError(f"give one grid size per leg ({legs}), not {len(nodes)}")
    if min(nodes) < 1:
        raise ValueError("every leg needs at least one interval")
    return nodes


def split_nodes(N: int, durations: Sequence[float] | np.ndarray) -> tuple[int, ...]:
    """N intervals shared among legs in proportion to their durations (at least one
    each; the total is N).
    """
    d = np.asarray(durations, float)
    if len(d) == 1:
        return (int(N),)
    share = np.maximum(1, np.floor(N * d / d.sum()).astype(int))
    while share.sum() < N:  # the remainder to the legs with the coarsest steps
        share[int(np.argmax(d / share))] += 1
    while share.sum() > N and share.max() > 1:
        share[int(np.argmax(share))] -= 1
    return tuple(int(n) for n in share)


def round_nodes(n: float) -> int:
    """Grid sizes in steps of 10 (20 at least)."""
    return max(20, int(math.ceil(n / 10.0)) * 10)


def leg_switches(problem: Problem, p: Switches) -> tuple[int, ...]:
    """p of every leg: an int for all legs, or one per leg (checked)."""
    legs = problem.legs
    counts = ((int(np.squeeze(p)),) * legs if np.ndim(p) == 0
              else tuple(int(q) for q in np.atleast_1d(p)))
    if len(counts) != legs:
        raise ConfigError(f"give one switch count per leg ({legs}), not {len(counts)}",
                          key="stpp.leg_switches")
    return counts


def arcs_per_leg(problem: Problem, p: Switches) -> tuple[int, ...]:
    """Arcs per leg of STPP_p: p_l + 1 each."""
    return tuple(q + 1 for q in leg_switches(problem, p))


def grid_leg_ends(leg_node_counts: Sequence[int], n_intervals: int) -> np.ndarray:
    """The grid index of every leg's ends of an NLP solution with legs of
    ``leg_node_counts`` intervals (0 and N for one leg or none recorded).
    """
    if len(leg_node_counts) < 2:
        return np.array([0, int(n_intervals)])
    return junction_nodes(leg_node_counts)
