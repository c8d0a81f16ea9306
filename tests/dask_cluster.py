"""A small local Dask cluster for the tests: 2 worker processes, 1 thread each, no dashboard."""
from __future__ import annotations

__all__ = ["local_cluster"]


def local_cluster():
    """Generator for a module-scoped fixture: yields a connected ``distributed.Client``."""
    import pytest

    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
