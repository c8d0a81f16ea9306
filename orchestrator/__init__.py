"""Scenarios, the co-simulation master over FMUs, sweeps, export, metrics, plots, report and the CLI."""

__all__: list[str] = []
