"""path stage."""
