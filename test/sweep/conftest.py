"""The sweep tests' fixture: the sweep of sweepcase.SPEC run once, on an embedded
LocalCluster of two workers. ``sweepcase`` lives next to this file; pytest runs with
``--import-mode=importlib``, which does not put test folders on sys.path, so add it here."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from sweepcase import SPEC  # noqa: E402


@pytest.fixture(scope='session')
def local_sweep(tmp_path_factory):
    """The sweep of SPEC on a LocalCluster of two worker processes."""
    import robot_2r
    out = tmp_path_factory.mktemp('sweep') / 'local'
    result = robot_2r.sweep(SPEC, out=out, workers=2)
    assert result.failed == [] and len(result.table) == 4
    return result
