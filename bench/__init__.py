"""Benchmarks: each script runs a candidate and its baseline side by side in one process and prints
the ratio; figures are recorded in BENCHMARKS.md. Run them from the checkout as modules, e.g.
``.venv/bin/python -m bench.render_speed``."""
