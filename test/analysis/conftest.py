"""Fixtures of the analysis tests: synthetic bags written once per session.

The helper module ``synthetic`` lives next to this file; pytest runs with
``--import-mode=importlib``, which does not put test folders on sys.path, so add it here.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import synthetic  # noqa: E402


@pytest.fixture(scope='session')
def sim_bags(tmp_path_factory) -> dict[str, Path]:
    """Closed-loop model runs written as bags: free, wall, box and disk (2.5 s each)."""
    root = tmp_path_factory.mktemp('sim_bags')
    out = {}
    for name in ('free', 'contact_wall', 'contact_box', 'contact_disk'):
        rec = synthetic.simulate(synthetic.resolved_config(name), 2.5)
        out[name] = synthetic.write_bag(root / name, rec)
    return out


@pytest.fixture(scope='session')
def sim_recordings() -> dict[str, synthetic.Recording]:
    """Short closed-loop recordings (0.6 s) to compare a loaded bag with, value by value."""
    return {name: synthetic.simulate(synthetic.resolved_config(name), 0.6)
            for name in ('free', 'contact_wall')}
