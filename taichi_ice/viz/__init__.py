"""Pictures without a display: maps, particle splats, tide figures."""
