"""Benchmarks: solve time and landing quality (scripts run with ``python -m benchmarks.<name>``)."""
