"""auvplan.batch."""
