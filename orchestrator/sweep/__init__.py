"""Many runs: preparing a scenario's runs, executing them (local processes, Dask), the resumable store."""

__all__: list[str] = []
