"""auvplan.analysis."""
