"""Benchmarks behind `muc-ros bench`: each area module exposes `run(quick: bool) -> list[BenchRow]`."""
