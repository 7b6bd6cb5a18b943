"""tour stage."""
