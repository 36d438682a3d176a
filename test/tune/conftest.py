"""The tuning tests' shared study spec and a one-worker Dask cluster. ``tunecase`` lives next
to this file; pytest runs with ``--import-mode=importlib``, so add the folder to sys.path."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope='module')
def one_worker():
    """A Dask client of a LocalCluster of one single-threaded worker process: trials one at
    a time, so a seeded study is the same every time."""
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        yield client
