"""Benchmarks: the simulator's speed for accuracy (window, placement, rows, continuation), its
stability at extreme parameters, and the analysis's throughput. Each study is a CLI suite of
``cellwet bench``."""
