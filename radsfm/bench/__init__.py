"""Benchmarks (`radsfm bench NAME`): seeded A/B runs against peers on the same input."""
