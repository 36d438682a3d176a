"""The suite's topic contract: names, message types, units, frames and QoS (docs/design.md).

Pure data, so that nodes, the recorder, the analysis and the tests name the same topics;
the QoS profiles (``DATA_QOS``, ``DATA_WRITER_QOS``, ``LATCHED_QOS``, ``READY_QOS``) are rclpy
objects built on first use, so importing this module imports no ROS. Every stamp is
simulation time.

Data topics are reliable and volatile: lockstep needs every message delivered exactly once.
Their readers keep all (``DATA_QOS``); a run's writers keep the last WRITER_DEPTH samples
(``DATA_WRITER_QOS``; the replay of a bag writes keep-all, held back by a slow reader). A
keep-all writer keeps each sample until every reliable reader has acknowledged it: a reader that never does (a paused ``ros2 topic echo``) fills its history
(Fast DDS: 5000 samples) and the next publish blocks, then fails. A keep-last writer drops
its oldest sample instead, lost only for a reader that has not acknowledged it by then, and
the suite's readers acknowledge each sample on arrival, a step or a retransmission (a
heartbeat period, 0.1 s) behind; the recorder's progress (RECORDED_TOPIC) keeps lockstep
within RECORDER_WINDOW steps of the bag. History is no part of DDS QoS matching: a reader
of any history matches these writers. The latched topics (the contact object, readiness
reports) are reliable, transient-local, depth 1, so a late reader still gets the latest
sample.
"""
from __future__ import annotations

CLOCK = '/clock'                                 # rosgraph_msgs/msg/Clock, t_k
JOINT_STATES = '/joint_states'                   # q (rad), qd (rad/s), effort = tau applied over the step ending at t_k
TARGET_POSE = '/target_pose'                     # p~(t_k), frame base, z = 0, identity orientation
TARGET_TWIST = '/target_twist'                   # v~(t_k), frame base
EFFORT_COMMAND = '/effort_command'               # total tau (N m) answering the state stamped t_k
CONTROLLER_FORCE = '/impedance_controller/force'  # F of eq. 3.11 on point C (N, frame base)
CONTROLLER_TERMS = '/impedance_controller/torque_terms'  # tau_g, tau_f, tau_i per joint (N m)
CONTACT_WRENCH = '/contact/wrench'               # force of the object on point C (N, frame base)
CONTACT_STATE = '/contact/state'                 # vector.x = penetration (m), .y = signed distance (m), .z = 1 in contact else 0
CONTACT_MARKERS = '/contact/markers'             # the object, for RViz / Foxglove (latched)
EXTERNAL_EFFORT = '/plant/external_effort'       # J(q_k)^T F_k (N m) the plant applied over the step ending at t_k
TARGET_MARKERS = '/target_markers'               # the target ellipse, for RViz / Foxglove (latched)
ARM_MARKERS = '/robot_2r/arm_markers'            # the arm, target, object and contact force at display rate
PARAMETER_CHANGES = '/robot_2r/parameter_changes'  # JSON {node, name, old, new, step, stamp_ns}: a live change taking effect

JOINT_NAMES = ('joint1', 'joint2')
BASE_FRAME = 'base'
TERM_NAMES = ('gravity/joint1', 'gravity/joint2', 'friction/joint1', 'friction/joint2',
              'impedance/joint1', 'impedance/joint2')

TYPES = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    TARGET_POSE: 'geometry_msgs/msg/PoseStamped',
    TARGET_TWIST: 'geometry_msgs/msg/TwistStamped',
    EFFORT_COMMAND: 'sensor_msgs/msg/JointState',
    CONTROLLER_FORCE: 'geometry_msgs/msg/WrenchStamped',
    CONTROLLER_TERMS: 'sensor_msgs/msg/JointState',
    CONTACT_WRENCH: 'geometry_msgs/msg/WrenchStamped',
    CONTACT_STATE: 'geometry_msgs/msg/Vector3Stamped',
    CONTACT_MARKERS: 'visualization_msgs/msg/MarkerArray',
    EXTERNAL_EFFORT: 'sensor_msgs/msg/JointState',
    TARGET_MARKERS: 'visualization_msgs/msg/MarkerArray',
    ARM_MARKERS: 'visualization_msgs/msg/MarkerArray',
    PARAMETER_CHANGES: 'std_msgs/msg/String',
}

# The lockstep contract proper: what a node of the user's must publish to take a role.
CONTRACT = (CLOCK, JOINT_STATES, TARGET_POSE, TARGET_TWIST, EFFORT_COMMAND, CONTACT_WRENCH)

# Topics carrying exactly one message per lockstep step.
STEP_TOPICS_CORE = (CLOCK, JOINT_STATES, TARGET_POSE, TARGET_TWIST, EFFORT_COMMAND)
STEP_TOPICS_DIAGNOSTICS = (CONTROLLER_FORCE, CONTROLLER_TERMS)
STEP_TOPICS_CONTACT = (CONTACT_WRENCH, CONTACT_STATE, EXTERNAL_EFFORT)
# The per-step extras beyond the core contract, each behind its node's publish_diagnostics.
STEP_TOPICS_EXTRAS = STEP_TOPICS_DIAGNOSTICS + (CONTACT_STATE, EXTERNAL_EFFORT)
LATCHED_TOPICS = (CONTACT_MARKERS, TARGET_MARKERS)
# Topics carrying a message now and then, not one a step (stamped in simulation time: the
# arm markers by their first marker's stamp, a parameter change by its JSON stamp_ns).
EVENT_TOPICS = (ARM_MARKERS, PARAMETER_CHANGES)
# Every topic of the suite with one message a step (a lockstep bag holds each step's).
STEP_TOPICS = tuple(t for t in TYPES if t not in LATCHED_TOPICS and t not in EVENT_TOPICS)

# Key of the bag's metadata custom_data entry holding the run's resolved parameters (JSON:
# {node_name: {parameter: value}}), so a bag carries the configuration that produced it.
BAG_CONFIG_KEY = 'robot_2r.config'

# Who publishes what (the readiness handshake and the recorder derive their lists from it).
PUBLISHES = {
    'plant': (CLOCK, JOINT_STATES, EXTERNAL_EFFORT),
    'trajectory_generator': (TARGET_POSE, TARGET_TWIST, TARGET_MARKERS),
    'impedance_controller': (EFFORT_COMMAND, CONTROLLER_FORCE, CONTROLLER_TERMS),
    'contact_emulator': (CONTACT_WRENCH, CONTACT_STATE, CONTACT_MARKERS),
    'arm_display': (ARM_MARKERS,),
}

# Readiness reports of the suite's own nodes (std_msgs/String, JSON), latched.
READY_TOPIC = '/robot_2r/ready'
# The plant's word on the publisher each of its inputs is bound to (std_msgs/String, JSON
# {"bound": {topic: GID hex}}), latched: in lockstep the recorder binds those topics to the
# same publishers, so the bag holds what the plant applied (robot_2r.nodes.binding).
BINDINGS_TOPIC = '/robot_2r/bindings'
# The recorder's progress (rosgraph_msgs/Clock: the latest step every recorded topic has
# reached), so that in lockstep the plant keeps within a few steps of it (its
# RECORDER_WINDOW): a writer of WRITER_DEPTH then never drops a sample the recorder has yet
# to receive.
# Free-running nothing waits for the recorder: a writer of rclpy's default depth 10 can lose
# samples there (examples/README.md); WRITER_DEPTH is 1 s of steps at real time.
RECORDED_TOPIC = '/robot_2r/recorded'
# Samples a data writer keeps for readers that have not acknowledged them (DATA_WRITER_QOS):
# 1 s at the default step (1 ms) free-running in real time, 100 heartbeat periods (0.1 s,
# robot_2r/fastdds.py) of retransmissions, far beyond lockstep's window of 8 steps.
WRITER_DEPTH = 1000

def recorded_topic(entry: str) -> tuple[str, str | None]:
    """(topic, message type) of an entry of ``bag_recorder.topics``: a topic of ``TYPES``
    by its name alone ('/impedance_controller/force'), any other with its type after a
    colon ('/my_controller/error:geometry_msgs/msg/Vector3Stamped'; a ROS name holds no
    colon). The type is None for an entry that names neither."""
    name, _, kind = entry.partition(':')
    return name, kind or TYPES.get(name)


_QOS = ('DATA_QOS', 'DATA_WRITER_QOS', 'LATCHED_QOS', 'READY_QOS')


def __getattr__(name: str):
    """The QoS profiles, built (and cached) on first use so this module needs no rclpy."""
    if name not in _QOS:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    data = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
    writer = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=WRITER_DEPTH,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    globals().update(DATA_QOS=data, DATA_WRITER_QOS=writer, LATCHED_QOS=latched, READY_QOS=latched)
    return globals()[name]
