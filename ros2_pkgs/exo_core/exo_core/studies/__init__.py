"""Studies and applications built on the physics: the seed 000 sweep, offline replay, benchmarks, reports."""
