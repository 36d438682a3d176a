"""The one figure robot-2r-sim prints after a run: RMS tracking error, from the bag."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from robot_2r.errors import Robot2RError


def rms_tracking_error(bag: Path) -> float | None:
    """RMS over the run of |p~(t_k) - p(q_k)| (m), p recomputed from /joint_states."""
    from rosbags.highlevel import AnyReader

    from robot_2r import config as cfg
    from robot_2r import topics
    from robot_2r.model.arm import forward_kinematics
    try:
        with AnyReader([Path(bag)]) as reader:
            import json
            arm_values = cfg.defaults()[cfg.SHARED]
            q, p_t = {}, {}
            for conn, ns, raw in reader.messages(
                    connections=[c for c in reader.connections
                                 if c.topic in (topics.JOINT_STATES, topics.TARGET_POSE)]):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.topic == topics.JOINT_STATES:
                    q[ns] = msg.position
                else:
                    p_t[ns] = (msg.pose.position.x, msg.pose.position.y)
    except Exception as err:
        raise Robot2RError(f'{bag}: {err}') from err
    stamps = sorted(set(q) & set(p_t))
    if not stamps:
        return None
    arm = cfg.arm_parameters(arm_values)
    err = [np.hypot(*(np.array(p_t[s]) - forward_kinematics(q[s], arm))) for s in stamps]
    return float(np.sqrt(np.mean(np.square(err))))
