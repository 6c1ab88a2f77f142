"""Benchmarks (never timed tests): named cases and their runners; see the README's Benchmarks."""
