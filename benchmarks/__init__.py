"""Speed benchmarks of mpfield (bench_*.py, results in RESULTS.md); the paper reproduction is in paper/."""
