"""What runs produce: export (CSV, MAT, HDF5, manifest), metrics, plots, aggregation, the output folder."""

__all__: list[str] = []
