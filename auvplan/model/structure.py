"""Switching structure of a piecewise-constant control: bang and interior arcs.

Each thrust component of an NLP control is cut into arcs on which it sits at its lower
bound (``lower``), at its upper bound (``upper``) or strictly inside (``interior``: a
transition or a singular arc). Arcs shorter than ``min_duration`` are merged into the
previous arc (or the next one, at the start), except where consecutive short arcs
together last ``min_duration`` or more: such a stretch chatters between the bounds at
the grid's frequency and is one ``interior`` (singular) arc. It is stored under
``/structure`` in NLP result files and printed by ``auvplan show``; STPP's starts come
from :func:`auvplan.methods.stpp.warmstart.segment`.
"""
from __future__ import annotations

import numpy as np

from auvplan.config.loader import CONTROL_NAMES

KINDS = {"lower": -1, "interior": 0, "upper": 1}


def classify(tau, tau_min, tau_max, tol=1e-3):
    """Per interval and component: -1 at the lower bound, +1 at the upper, 0 inside.

    Parameters
    ----------
    tau : ndarray, shape (N, 6)
    tau_min, tau_max : ndarray, shape (6,)
    tol : float
        Distance to a bound, relative to the range tau_max - tau_min.

    Returns
    -------
    ndarray of int, shape (N, 6)
    """
    span = tau_max - tau_min
    out = np.zeros(tau.shape, dtype=int)
    out[tau <= tau_min + tol * span] = -1
    out[tau >= tau_max - tol * span] = 1
    return out


def switching_structure(time, tau, tau_min, tau_max, tol=1e-3, min_duration=None,
                        control_names=None):
    """The arcs of each thrust component.

    Parameters
    ----------
    time : ndarray, shape (N + 1,)
        Grid times, s.
    tau : ndarray, shape (N, 6)
        Control, constant on each interval.
    tau_min, tau_max : ndarray, shape (6,)
    tol : float
        See :func:`classify`.
    min_duration : float, optional
        Arcs shorter than this (s) are merged into a neighbour; default 1 % of T.
    control_names : sequence of str, optional
        The controls' names (default X ... N for six, else u0, u1, ...).

    Returns
    -------
    dict
        ``{name: [{"kind": "upper"|"lower"|"interior", "start": s, "end": s,
        "mean": value}, ...]}`` for each control.
    """
    time = np.asarray(time, float)
    tau = np.asarray(tau, float)
    if min_duration is None:
        min_duration = 0.01 * (time[-1] - time[0])
    codes = classify(tau, np.asarray(tau_min), np.asarray(tau_max), tol)
    names = {v: k for k, v in KINDS.items()}
    out = {}
    names_j = tuple(control_names) if control_names is not None else CONTROL_NAMES \
        if tau.shape[1] == len(CONTROL_NAMES) else tuple(f"u{j}" for j in range(tau.shape[1]))
    for j, name in enumerate(names_j):
        arcs: list[list[int]] = []  # [code, first interval, last interval + 1]
        for k, c in enumerate(codes[:, j]):
            if arcs and arcs[-1][0] == c:
                arcs[-1][2] = k + 1
            else:
                arcs.append([c, k, k + 1])
        arcs = _chattering_as_interior(arcs, time, min_duration)
        merged: list[list[int]] = []
        for arc in arcs:
            short = time[arc[2]] - time[arc[1]] < min_duration
            if merged and (short or merged[-1][0] == arc[0]):
                merged[-1][2] = arc[2]  # absorb a sliver (or a repeat) into the previous
            elif merged and time[merged[-1][2]] - time[merged[-1][1]] < min_duration:
                merged[-1] = [arc[0], merged[-1][1], arc[2]]  # a leading sliver
            else:
                merged.append(list(arc))
        out[name] = [{"kind": names[c], "start": float(time[a]), "end": float(time[b]),
                      "mean": float(tau[a:b, j].mean())} for c, a, b in merged]
    return out


def _chattering_as_interior(arcs, time, min_duration):
    """Replace each run of consecutive arcs shorter than ``min_duration`` that together
    last at least ``min_duration`` by one interior arc ([code, first, end] lists).
    """
    out: list = []
    group: list = []

    def flush():
        if group and time[group[-1][2]] - time[group[0][1]] >= min_duration \
                and len({c for c, _, _ in group}) > 1:
            out.append([0, group[0][1], group[-1][2]])
        else:
            out.extend(group)
        group.clear()

    for arc in arcs:
        if time[arc[2]] - time[arc[1]] < min_duration:
            group.append(arc)
        else:
            flush()
            out.append(arc)
    flush()
    return out
