"""Grid refinement of the NLP: a policy checks each solved level, then gives the next
grid or ends the chain (docs/methods.md, "Grids"), like the refinement objects of
Dymos' ``grid_refinement``.

:class:`AutomaticRefinement` (no ``refine`` in the settings) chooses the grids from
the vehicle: the first keeps h |lambda_max| within :data:`COLD_MARGIN` of Heun's
stability bound (:mod:`auvplan.model.stability`) for the estimated T; levels then
grow by :data:`REFINE_FACTOR` (more when the flown control is far off, Heun's error
going as h^2) until the step is stable for the solved T, the Richardson estimate of
the error in T is within ``accuracy`` and the flown control ends within
``flight_tolerance`` of the target. :class:`FixedSchedule` solves an explicit
``refine`` as given, with a warning for every level that breaks the stability bound.
"""
from __future__ import annotations

import abc
import math
from collections.abc import Callable, Sequence

import numpy as np

from auvplan.config.loader import NlpSettings
from auvplan.methods.result import LevelStats
from auvplan.model.legs import Nodes, round_nodes, split_nodes
from auvplan.model.stability import DEFAULT_MARGIN, Stiffness

#: Refinement factor of the automatic grids, and the largest one: a level whose flown
#: control misses the target by e refines by sqrt(e / flight_tolerance) (Heun's error
#: goes as h^2), within [REFINE_FACTOR, MAX_FACTOR].
REFINE_FACTOR = 2
MAX_FACTOR = 4
#: Fraction of the stability bound used by the first automatic grid. It is built for
#: the *estimated* T, which can fall short of the optimum by tens of percent, and cold
#: starts near the edge of the bound converge badly (paper vehicle, 10 m sideways:
#: no start converged in 300 iterations at h |lambda| = 1.7, all did at 1.2).
COLD_MARGIN = 0.5



def stability_warning(stiff: Stiffness, durations: Sequence[float] | np.ndarray, nodes: Nodes,
                      margin: float, what: str) -> str:
    """The warning of a grid whose coarsest leg breaks the stability bound ("" if none
    does).
    """
    ratios = [stiff.step_ratio(T, n) for T, n in zip(durations, nodes, strict=True)]
    k = int(np.argmax(ratios))
    ratio, T, N = ratios[k], float(durations[k]), int(nodes[k])
    if ratio <= margin + 1e-12:
        return ""
    leg = f" (leg {k + 1})" if len(nodes) > 1 else ""
    return (f"N = {N}{leg} breaks Heun's stability bound for the {what} T = {T:.4g} s: "
            f"h |lambda| = {2 * ratio:.3g} > {2 * margin:.3g} (fastest mode "
            f"{stiff.rate:.3g} 1/s); the NLP may exploit numerical growth; use N >= "
            f"{stiff.min_nodes(T, margin)} or the automatic grid")


class RefinementPolicy(abc.ABC):
    """Chooses the NLP's grids.

    Parameters
    ----------
    settings : NlpSettings
    stiff : Stiffness or None
        The vehicle's fastest mode (None for a problem without a vehicle).
    warn : callable
        ``warn(message)`` records a warning of the solve ("" is ignored).
    """

    #: Each level's control is flown (its ``flight_error`` measured).
    flies_levels: bool = False
    #: The first grid is the last: its winner is polished on it to ``tol``.
    polish_first: bool = False

    def __init__(self, settings: NlpSettings, stiff: Stiffness | None,
                 warn: Callable[[str], None]):
        self.settings, self.stiff, self.warn = settings, stiff, warn
        self.margin = settings.margin if settings.margin is not None else DEFAULT_MARGIN

    @abc.abstractmethod
    def first_grid(self, T_legs: np.ndarray, T_plan: np.ndarray | None) -> Nodes:
        """The first grid, intervals per leg, for the legs' estimated durations (s)
        and those of a given plan (None without one).
        """

    @abc.abstractmethod
    def next_grid(self, levels: Sequence[LevelStats], durations: np.ndarray) -> Nodes | None:
        """After a converged level (the last of ``levels``, its legs' solved
        durations in s): the next grid, or None when the chain is done.
        """

    def stable(self, stats: LevelStats) -> bool:
        """The level's step is within the stability margin for its solved T."""
        return self.stiff is None or stats.step_ratio <= self.margin + 1e-12


class FixedSchedule(RefinementPolicy):
    """The grids of ``settings.refine``, in order, each shared among the legs in
    proportion to their durations.
    """

    def __init__(self, settings: NlpSettings, stiff: Stiffness | None,
                 warn: Callable[[str], None]):
        super().__init__(settings, stiff, warn)
        self.refine = tuple(settings.refine or ())
        self.polish_first = len(self.refine) == 1

    def first_grid(self, T_legs: np.ndarray, T_plan: np.ndarray | None) -> Nodes:
        """See :meth:`RefinementPolicy.first_grid`."""
        nodes = split_nodes(self.refine[0], T_legs)
        if self.stiff is not None:
            self.warn(stability_warning(self.stiff, T_legs, nodes, self.margin,
                                        "estimated"))
        return nodes

    def next_grid(self, levels: Sequence[LevelStats], durations: np.ndarray) -> Nodes | None:
        """See :meth:`RefinementPolicy.next_grid`."""
        if self.stiff is not None:
            self.warn(stability_warning(self.stiff, durations, levels[-1].leg_nodes,
                                        self.margin, "solved"))
        if len(levels) == len(self.refine):
            return None
        return split_nodes(self.refine[len(levels)], durations)


class AutomaticRefinement(RefinementPolicy):
    """Grids from the vehicle's stability bound, refined until T and the flown control
    have converged (module docstring).

    Parameters
    ----------
    first_level_only : bool
        Stop at the first level whose step is stable for its solved T (the STPP warm
        start needs the switching structure, not the last digit of T).
    """

    def __init__(self, settings: NlpSettings, stiff: Stiffness | None,
                 warn: Callable[[str], None], first_level_only: bool = False):
        super().__init__(settings, stiff, warn)
        self.first_level_only = first_level_only
        self.flies_levels = not first_level_only

    def first_grid(self, T_legs: np.ndarray, T_plan: np.ndarray | None) -> Nodes:
        """See :meth:`RefinementPolicy.first_grid`."""
        stiff = self.stiff
        cold_margin = min(self.margin, COLD_MARGIN)
        nodes = tuple(round_nodes(stiff.min_nodes(T, cold_margin)) if stiff else 100
                      for T in T_legs)
        if T_plan is not None and stiff is not None:
            nodes = tuple(max(n, round_nodes(stiff.min_nodes(T, cold_margin)))
                          for n, T in zip(nodes, T_plan, strict=True))
        return nodes

    def next_grid(self, levels: Sequence[LevelStats], durations: np.ndarray) -> Nodes | None:
        """See :meth:`RefinementPolicy.next_grid`."""
        stats, settings, stiff = levels[-1], self.settings, self.stiff
        stable = self.stable(stats)
        if self.first_level_only and stable:
            return None
        if (stable and stats.time_error <= settings.accuracy
                and stats.flight_error <= settings.flight_tolerance):
            return None
        factor: float = REFINE_FACTOR
        if stats.flight_error > settings.flight_tolerance:  # Heun: the error goes as h^2
            need = math.sqrt(stats.flight_error / settings.flight_tolerance) * 1.1
            factor = max(factor, min(need, MAX_FACTOR))
        nodes = stats.leg_nodes
        nxt = tuple(
            max(round_nodes(factor * n) if factor > REFINE_FACTOR else REFINE_FACTOR * n,
                round_nodes(stiff.min_nodes(t, self.margin)) if stiff is not None else 0)
            for n, t in zip(nodes, durations, strict=True))
        if sum(nxt) > settings.max_nodes:
            self.warn(f"the automatic grid stopped at N = {stats.nodes} (max_nodes "
                      f"{settings.max_nodes}): estimated error in T "
                      f"{stats.time_error:.2g} (accuracy {settings.accuracy:g}), flight "
                      f"error {stats.flight_error:.2g}")
            if stiff is not None:
                self.warn(stability_warning(stiff, durations, nodes, self.margin,
                                            "solved"))
            return None
        return nxt


def policy_for(settings: NlpSettings, stiff: Stiffness | None, warn: Callable[[str], None],
               first_level_only: bool = False) -> RefinementPolicy:
    """The policy of the settings: :class:`FixedSchedule` for an explicit ``refine``,
    else :class:`AutomaticRefinement`.
    """
    if settings.refine is not None:
        return FixedSchedule(settings, stiff, warn)
    return AutomaticRefinement(settings, stiff, warn, first_level_only)
