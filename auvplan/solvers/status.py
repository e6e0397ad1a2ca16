"""The statuses every solve reports (docs/format.md, ``status``)."""

#: Statuses that count as a solution.
CONVERGED = ("optimal", "acceptable")
