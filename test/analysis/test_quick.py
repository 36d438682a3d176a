"""quick: robot-2r-sim's RMS tracking error, against the full analysis of the same bag."""
from __future__ import annotations

import math
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from robot_2r.analysis import metrics
from robot_2r.analysis.bag import custom_data, load_run
from robot_2r.analysis.quick import rms_tracking_error


def _as_sqlite3(folder: Path, out: Path) -> Path:
    """The bag copied, message for message and with its custom data, to SQLite3 storage."""
    with AnyReader([folder]) as reader, Writer(out, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        for key, value in custom_data(reader, folder).items():
            writer.set_custom_data(key, value)
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=reader.typestore)
                 for c in reader.connections}
        for c, ns, raw in reader.messages():
            writer.write(conns[c.id], ns, raw)
    return out


@pytest.mark.parametrize('name', ['free', 'contact_wall'])
def test_it_equals_the_analysis_tracking_rms(sim_bags, tmp_path, name):
    """The same figure as robot-2r-analyze's tracking.rms_m (its own reader, vectorised
    kinematics), from the MCAP bag through its indexes and from a SQLite3 copy through
    rosbags."""
    expected = metrics.compute(load_run(sim_bags[name]))['tracking']['rms_m']
    assert expected > 0
    got = rms_tracking_error(sim_bags[name])
    assert math.isclose(got, expected, rel_tol=1e-12), (got, expected)
    copy = _as_sqlite3(sim_bags[name], tmp_path / 'sqlite')
    assert not list(copy.glob('*.mcap'))
    assert math.isclose(rms_tracking_error(copy), expected, rel_tol=1e-12)
