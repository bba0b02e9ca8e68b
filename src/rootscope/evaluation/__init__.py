"""Benchmarks against exact ground truth: skeleton accuracy (Table I) and speed."""
