"""Benchmarks that run real graphs (they import every layer, so they live in the CLI)."""
