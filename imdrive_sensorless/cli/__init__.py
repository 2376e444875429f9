"""Command-line entry points (simulate, replay, identify, record, bench)."""
