"""taichitrack's benchmarks (accuracy, speed, peak memory): run ``benchmarks/run.py``."""
