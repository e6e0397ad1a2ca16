"""auvplan.outputs."""
