"""Sweeps and Monte Carlo over a twin's graph: many runs as one job (``pneumatic-twins sweep``).

Modules: ``spec`` (what varies: KEY=SPEC, YAML spec files, the run plan and per-run seeds),
``engine`` (``run_one``: (graph, overrides, seed) -> row; the serial / local pool / Dask engines),
``table`` (the row journal, results.csv and results.parquet), ``driver`` (``run_sweep``: validate,
run, resume), ``plot`` (``sweep-plot``), ``cli`` (the CLI plugin). docs/sweeps.md.
"""
