"""cell stage."""
