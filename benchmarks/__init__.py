"""TSP-Bot benchmarks: `python -m benchmarks [STAGE ...] [--quick]` (see README)."""
