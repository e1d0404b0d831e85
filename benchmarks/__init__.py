"""Benchmark harnesses: ``python -m benchmarks.<name>``. They print honest medians."""
