"""The interface between the NLP method and its Ipopt backends (docs/methods.md,
"Backends"): a :class:`Backend` compiles the Pyomo model of a problem on one grid
into a :class:`Compiled` NLP, which is initialised, solved and read back.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

from auvplan.solvers.ipopt import SolveReport

__all__ = ["Backend", "Compiled", "SolveReport"]


class Compiled:
    """The NLP of a problem on one grid, compiled for a backend.

    Subclass contract: :meth:`initialise` sets the start (T, states (N + 1, 12),
    thrusts (N, 6)) and, for a warm start, the defect multipliers (N, 12) and the
    thrust-bound multipliers z_U - z_L (N, 6); :meth:`solve` solves from it (with
    :func:`merge_options`' options of a warm start, or of a ``feasible`` cold start)
    and returns a :class:`SolveReport`, after which :meth:`extract` gives the point and
    the multipliers (an :class:`auvplan.methods.nlp.transcription.Iterate`) and the next
    :meth:`solve` starts from them. ``monitor``, if set, is called as ``monitor(label,
    iteration, objective, infeasibility)`` by backends that see Ipopt's iterations.
    ``setup_times`` holds the wall times of the compilation (s, by stage), which a
    report's ``times`` do not repeat.
    """

    monitor: Callable | None = None
    setup_times: dict = {}

    def initialise(self, T, chi, tau, costate=None, bound_dual=None):  # pragma: no cover
        """Set the start (see the class docstring)."""
        raise NotImplementedError

    def solve(self, warm_start: bool = False,
              feasible: bool = False) -> SolveReport:  # pragma: no cover
        """Solve from the start; a :class:`SolveReport`."""
        raise NotImplementedError

    def extract(self):  # pragma: no cover
        """The point and multipliers, an :class:`~auvplan.methods.nlp.transcription.Iterate`."""
        raise NotImplementedError


class Backend:
    """An Ipopt backend of the Pyomo model. Subclasses implement :meth:`compile`."""

    name = "?"

    def compile(self, problem, N: int | Sequence[int], options: dict,
                smoothing: float = 0.0) -> Compiled:  # pragma: no cover
        """The NLP of ``problem`` on N intervals, compiled (``setup_times`` says what it
        took: ``build``, ``nl_write``, ``import``, ``setup``); ``smoothing`` is rho
        (s), the weight of the objective's thrust-effort term (docs/model.md
        section 5; 0: the objective is T).
        """
        raise NotImplementedError

    @staticmethod
    def available() -> bool:
        """Whether the backend can run on this machine."""
        return True
