"""What the suite's own marker bytes cost (robot_2r.wire_markers): a display frame (the arm
with target and contact force, 4 markers), the object and the target ellipse (121 points),
encoded by ``encode_marker_array`` against rclpy's ``serialize_message`` of the same
MarkerArray (what the nodes published before, with stray memory in its padding), per call
(timeit, best of 5). Prints the figures; no ROS graph.

    .venv/bin/python benchmarks/bench_wire_markers.py
"""
from __future__ import annotations

import timeit


def main() -> None:
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import MarkerArray

    from robot_2r import wire_markers
    from robot_2r.model.arm import ArmParameters
    from robot_2r.model.contact import HalfPlane
    from robot_2r.model.trajectory import Ellipse
    from robot_2r.nodes.markers import arm_markers, ellipse_marker, object_marker
    cases = {
        'arm frame (4 markers)': arm_markers(5_000_000, (0.3, 0.4), ArmParameters(), (0.1, 0.5), (3.0, -4.0)),
        'object (1 marker)': [object_marker(HalfPlane(point=(-0.2, 0.0), normal=(1.0, 0.0)))],
        'ellipse (121 points)': [ellipse_marker(Ellipse())],
    }
    print(f'{"message":24s} {"bytes":>6s} {"wire_markers us":>16s} {"serialize_message us":>21s}')
    for name, markers in cases.items():
        ours = min(timeit.repeat(lambda m=markers: wire_markers.encode_marker_array(m), number=500, repeat=5)) / 500
        theirs = min(timeit.repeat(lambda m=markers: serialize_message(MarkerArray(markers=m)), number=500, repeat=5)) / 500
        size = len(wire_markers.encode_marker_array(markers))
        print(f'{name:24s} {size:6d} {ours * 1e6:16.1f} {theirs * 1e6:21.1f}')


if __name__ == '__main__':
    main()
