"""auvplan.methods."""
