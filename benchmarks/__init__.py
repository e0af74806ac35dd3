"""Benchmarks of wdpss-opt: each module exposes ``run(quick: bool) -> dict``."""
