"""nodes/base: the process runner behind each node's main()."""
from __future__ import annotations

import pytest

pytest.importorskip('rclpy')

from robot_2r.nodes import base  # noqa: E402
from robot_2r.nodes.bag_recorder import BagRecorder  # noqa: E402


def test_a_node_that_cannot_start_is_one_line_and_exit_2(tmp_path, capfd):
    """Any error from a node's constructor (here the recorder's bag folder under a plain
    file: an OSError, not one of ours) is one line naming the node, exit 2, and the
    Context is shut down: no traceback."""
    blocker = tmp_path / 'file'
    blocker.write_text('')
    code = base.run(BagRecorder, ['bag_recorder', '--ros-args', '-p', f'bag_path:={blocker}/bag'])
    err = capfd.readouterr().err
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith('bag_recorder: error: '), err
    assert 'Traceback' not in err


def test_a_bad_parameter_is_one_line_and_exit_2(capfd):
    code = base.run(BagRecorder, ['bag_recorder', '--ros-args', '-p', 'storage:=zip'])
    err = capfd.readouterr().err
    assert code == 2
    assert 'bag_recorder: error: ' in err and 'storage' in err and 'Traceback' not in err
