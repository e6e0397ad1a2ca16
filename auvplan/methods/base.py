"""The contract of a planning method.

A method is an object whose :meth:`Method.solve` turns a
:class:`~auvplan.model.problem.Problem` and the method's settings section into a
:class:`~auvplan.methods.result.Result`, in the way a SciPy ``OdeSolver`` subclass
turns a right-hand side into steps. The two methods:

- :class:`auvplan.methods.nlp.method.NlpMethod`: the discretised NLP, its grid
  refined by a :class:`~auvplan.methods.nlp.refinement.RefinementPolicy`;
- :class:`auvplan.methods.stpp.method.StppMethod`: STPP_p, started from an NLP's
  switching structure.

The contract:

- ``solve(problem, settings, progress) -> Result``; ``settings`` defaults to the
  mission's own section, ``progress(message)`` receives one line per stage;
- the result's ``status`` says whether it converged (:data:`CONVERGED`), and a result
  that did not is never reported as a solution; where no plan can fly the mission,
  ``status`` is ``infeasible`` and ``diagnosis`` says why, in physical terms;
- every returned optimum has been re-flown with DOP853 (its terminal error and
  waypoint misses are in the result);
- the method writes nothing: files are written by :mod:`auvplan.outputs`.
"""
from __future__ import annotations

import abc
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from auvplan.methods.result import CONVERGED

if TYPE_CHECKING:
    from auvplan.methods.result import Result
    from auvplan.model.problem import Problem

__all__ = ["CONVERGED", "Method", "Progress", "quiet"]


class Progress(Protocol):
    """Receives one line of progress per stage of a solve."""

    def __call__(self, message: str) -> None:
        """Say ``message``."""


def quiet(message: str) -> None:
    """A :class:`Progress` that says nothing."""


class Method(abc.ABC):
    """A planning method (module docstring)."""

    #: The method's name in result files and on the command line.
    name: ClassVar[str]

    @abc.abstractmethod
    def solve(self, problem: Problem, settings: Any = None,
              progress: Progress | None = None) -> Result:
        """Plan the problem.

        Parameters
        ----------
        problem : Problem
        settings : pydantic settings section, optional
            The method's section (``NlpSettings``, ``StppSettings``); defaults to the
            mission's.
        progress : callable, optional
            ``progress(message)``.

        Returns
        -------
        Result
        """
