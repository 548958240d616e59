"""Sweeps at scale: the spec, the executors (inline, process pool, Dask), the sweep driver, the
Parquet export, progress, the at-scale report, and the optimizers' benchmark (methods)."""
