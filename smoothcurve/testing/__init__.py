"""Planted scenarios for tests, benchmarks and notebooks."""
