"""Benchmarks (`scripts/bench`): figures with baselines measured in the same run; not part of the product."""
