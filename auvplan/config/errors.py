"""The project's own exceptions and the exit codes they map to.

Every error a user can cause is an :class:`AuvplanError` subclass that carries the
exit code the CLI returns for it; anything else escaping the library is a bug
(exit code 1).
"""
from __future__ import annotations

#: Exit codes shared by every command (docs/cli.md, "Exit codes and failure policy").
EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_INPUT = 2
EXIT_NOT_CONVERGED = 3


class AuvplanError(Exception):
    """Base class of the errors auvplan reports to the user as one line."""

    exit_code = EXIT_INTERNAL


class ConfigError(AuvplanError):
    """Invalid vehicle, mission or command-line input.

    The message has the form ``<file>:<line>: <key>: <problem>``; the parts that do
    not apply are left out.

    Parameters
    ----------
    problem : str
        What is wrong, in a few words.
    file : str, optional
        The file the value came from.
    key : str, optional
        Dotted key path inside the file, e.g. ``vehicle.inertia``.
    line : int, optional
        1-based line of the key in the file, where YAML gives it.
    """

    exit_code = EXIT_INPUT

    def __init__(self, problem: str, file: str | None = None, key: str | None = None,
                 line: int | None = None):
        self.problem, self.file, self.key, self.line = problem, file, key, line
        parts = []
        if file is not None:
            parts.append(f"{file}:{line}" if line is not None else str(file))
        if key:  # a key with a line break or a control character is shown quoted
            parts.append(str(key) if str(key).isprintable() else repr(str(key)))
        parts.append(problem)
        super().__init__(": ".join(parts))


class SolverError(AuvplanError):
    """A solver could not be set up or run (not: did not converge)."""

    exit_code = EXIT_INTERNAL


class ResultFileError(AuvplanError):
    """A result file that cannot be read as an auvplan result."""

    exit_code = EXIT_INPUT
