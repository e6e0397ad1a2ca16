"""auvplan.config."""
