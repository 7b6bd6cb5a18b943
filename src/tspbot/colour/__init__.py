"""colour stage."""
