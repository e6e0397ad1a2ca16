"""auvplan.numerics."""
