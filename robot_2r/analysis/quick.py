"""The one figure robot-2r-sim prints after a run: RMS tracking error, from the bag.

It streams the two topics it needs, so its memory does not grow with the run (the full
analysis, robot-2r-analyze, holds every topic in arrays), and reads only their records
when the bag is one indexed MCAP file, as the recorder writes it
(:mod:`robot_2r.analysis.mcap_index`; rosbags reads every record: 0.05 against 0.14 s for
a 10 s run)."""
from __future__ import annotations

import math
from pathlib import Path

from robot_2r.errors import Robot2RError


def rms_tracking_error(bag: Path) -> float | None:
    """RMS over the run of |p~(t_k) - p(q_k)| (m), p recomputed from /joint_states with the
    arm parameters the bag's own configuration holds; states and targets paired by stamp."""
    from rosbags.highlevel import AnyReader

    from robot_2r import config as cfg
    from robot_2r import topics
    from robot_2r.analysis.bag import config_from_custom, custom_data
    from robot_2r.analysis.mcap_index import indexed_messages
    path = Path(bag)
    wanted_topics = {topics.JOINT_STATES, topics.TARGET_POSE}
    try:
        files = sorted(path.glob('*.mcap')) if path.is_dir() else [path]
        found = indexed_messages(files[0], wanted_topics) \
            if len(files) == 1 and files[0].suffix == '.mcap' and (path / 'metadata.yaml').is_file() else None
        if found is not None:   # a bag folder of one indexed MCAP file: no reader to open
            config, _source = config_from_custom(custom_data(None, path))
            return _rms(found, cfg.arm_parameters(config[cfg.SHARED]))
        with AnyReader([path]) as reader:
            config, _source = config_from_custom(custom_data(reader, path))
            arm = cfg.arm_parameters(config[cfg.SHARED])
            wanted = [c for c in reader.connections if c.topic in wanted_topics]
            return _rms(((conn.topic, ns, raw) for conn, ns, raw in reader.messages(connections=wanted)), arm)
    except Robot2RError:
        raise
    except Exception as err:
        raise Robot2RError(f'{bag}: {err}') from err


def _rms(found, arm) -> float | None:
    """RMS of |p~ - p(q)| over the (topic, ns, bytes) of /joint_states and /target_pose,
    paired by stamp."""
    from robot_2r import topics, wire
    from robot_2r.model.arm import forward_kinematics
    pending_q: dict[int, tuple] = {}
    pending_p: dict[int, tuple] = {}
    total, count = 0.0, 0
    for topic, _ns, raw in found:
        if topic == topics.JOINT_STATES:
            ns, q, _qd = wire.read_joint_state_raw(bytes(raw))
            mine, other = pending_q, pending_p
            value = q
        else:
            ns, value = wire.read_point_raw(bytes(raw))
            mine, other = pending_p, pending_q
        if ns in other:
            partner = other.pop(ns)
            q, p_t = (value, partner) if mine is pending_q else (partner, value)
            p = forward_kinematics(q, arm)
            total += (p_t[0] - p[0]) ** 2 + (p_t[1] - p[1]) ** 2
            count += 1
        else:
            mine[ns] = value
    return math.sqrt(total / count) if count else None
