"""auvplan.model."""
