"""Any DDS on the wire: a controller written on plain Eclipse Cyclone DDS, with no ROS in its
process (test/cyclone_controller.py), takes the impedance controller's place in a lockstep
run, in one process and in many. It knows only the DDS-level contract of docs/design.md
section 10. The recorded path must equal the loop of the same law built from
robot_2r.model to 1e-9 rad.

Without ``fastdds.type_propagation`` in the suite's Fast DDS profile (robot_2r/fastdds.py)
Cyclone DDS rejects the type information of every suite endpoint, never hears
``/joint_states``, and the run stalls at t = 0.
"""
from __future__ import annotations

import json
import os
import select
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

import robot_2r  # noqa: E402
from robot_2r.domain import DomainLock  # noqa: E402
from robot_2r.model.arm import ArmParameters, gravity_vector  # noqa: E402
from robot_2r.model.closed_loop import PlantSettings, plant_step  # noqa: E402
from robot_2r.testing import read_bag_messages  # noqa: E402

CONTROLLER = Path(__file__).resolve().with_name('cyclone_controller.py')
# Cyclone DDS on the loopback interface only, unicast discovery: it sends its announcements
# to 127.0.0.1 at the ports of participant indices 0..32 (the suite's Fast DDS
# participants there, and they answer), as the suite's own do with
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
CYCLONE_LOCALHOST = ('<CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface address="127.0.0.1"/>'
                     '</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>'
                     '<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>'
                     '<Peers><Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>')
Q_REF, KP, KD = np.array((0.3, 1.2)), 80.0, 8.0  # the controller's defaults
DT_NS = 1_000_000   # config/robot_2r.yaml: dt 0.001 s
DURATION = 0.5
STEPS = 500
SETTINGS = PlantSettings(arm=ArmParameters(), dt_ns=DT_NS, torque_limit=(1000.0, 1000.0))  # Table 3.1
CDR_LE = b'\x00\x01\x00\x00'  # the encapsulation of plain CDR (XCDR1), little-endian


def pd_law(q, qd):
    """The controller's law, from the suite's model: tau = N(q) + kp (q_ref - q) - kd qd."""
    return gravity_vector(q, SETTINGS.arm) + KP * (Q_REF - q) - KD * np.asarray(qd)


def reference_path(steps: int = STEPS) -> np.ndarray:
    """q_k, k = 0..steps, of the same loop without DDS: the law sampled at t_k and held over
    the plant's step (robot_2r.model.closed_loop.plant_step), from rest at q = 0."""
    q, qd = np.zeros(2), np.zeros(2)
    path = [q]
    for _ in range(steps):
        q, qd, *_ = plant_step(q, qd, pd_law(q, qd), None, SETTINGS)
        path.append(q)
    return np.array(path)


def start_controller(domain_id: int, limit: float = 60.0) -> subprocess.Popen:
    """The Cyclone controller on DDS domain ``domain_id`` (the run's ROS domain), once it
    says its endpoints exist; its failure to start fails the test with its stderr."""
    env = dict(os.environ, CYCLONEDDS_URI=CYCLONE_LOCALHOST)
    proc = subprocess.Popen([sys.executable, str(CONTROLLER), str(domain_id)], env=env, text=True,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    readable = select.select([proc.stdout], [], [], limit)[0]  # a line, or its end when it died
    line = proc.stdout.readline() if readable else ''
    if line.strip() != 'ready':
        stop(proc)
        pytest.fail(f'the Cyclone DDS controller did not start: {line!r} {proc.stderr.read()[-2000:]}')
    return proc


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)


def recorded_raw(bag: Path, topic: str) -> list[bytes]:
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        return [raw for _, _, raw in reader.messages([c for c in reader.connections if c.topic == topic])]


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.parametrize('mode', ['in-process', 'processes'])
def test_a_cyclone_dds_controller_runs_a_lockstep_run_to_its_end(mode, tmp_path):
    lock = DomainLock(use_env=False)
    try:
        proc = start_controller(lock.domain_id)
        try:
            result = robot_2r.simulate('free', mode=mode, duration=DURATION, bag=tmp_path / 'bag',
                                       without=('impedance_controller',), domain_id=lock.domain_id)
            out, err = proc.communicate(timeout=30)  # its stdin closed: the run is over
        finally:
            stop(proc)
    finally:
        lock.release()
    assert result.ok and result.steps == STEPS, f'{result.failure}\n{err[-2000:]}'
    report = json.loads(out.splitlines()[-1])
    # Its reader matched the plant's writer of /joint_states, its writer the plant's and the
    # recorder's readers of /effort_command, and it answered every step (t_0 perhaps twice).
    assert report['writers_heard'] == 1 and report['readers_reached'] == 2, report
    assert sorted(set(report['answered'])) == [k * DT_NS for k in range(STEPS)]

    bag = read_bag_messages(tmp_path / 'bag', topics=['/joint_states', '/effort_command'])
    states = {stamp_ns(m): m for _, m in bag['/joint_states']}
    commands = bag['/effort_command']
    assert len(commands) == STEPS and sorted(states) == [k * DT_NS for k in range(STEPS)]
    for ns, cmd in commands:  # each answer: the state's stamp, the law of that state
        state = states[stamp_ns(cmd)]
        assert ns == stamp_ns(cmd) and list(cmd.name) == ['joint1', 'joint2']
        assert np.allclose(cmd.effort, pd_law(state.position, state.velocity), rtol=0, atol=1e-12)
    # What Cyclone DDS wrote, as the recorder received it: plain CDR, little-endian.
    assert {raw[:4] for raw in recorded_raw(tmp_path / 'bag', '/effort_command')} == {CDR_LE}

    reference = reference_path()
    worst = max(float(np.max(np.abs(np.asarray(m.position) - reference[ns // DT_NS]))) for ns, m in states.items())
    assert worst < 1e-9
