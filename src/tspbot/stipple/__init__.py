"""stipple stage."""
