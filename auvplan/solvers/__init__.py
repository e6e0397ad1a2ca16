"""auvplan.solvers."""
