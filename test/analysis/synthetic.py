"""Synthetic robot_2r bags for the analysis tests and the benchmark.

Two sources of data, both written as the bag recorder writes a lockstep run (docs/design.md
section 8: rosbag2, storage mcap, metadata version 9, one message per step topic per step,
bag timestamp = simulation stamp, the resolved configuration in ``custom_data``):

* :func:`simulate` -- the closed loop of the pure model (RK4 plant, impedance controller,
  penalty contact), stepped exactly as the node suite steps it. Realistic pictures and a
  power balance that holds to rounding.
* :func:`tracking_recording` -- a run whose answers are known in closed form: the joint
  angles put point C at ``p~(t) + offset(t)`` (inverse kinematics), and an optional contact
  force and penetration profile is given directly.

:func:`write_bag` serialises a :class:`Recording` with the rosbags typestore (independently
of the analysis' own fast CDR decoding), optionally with junk in the CDR padding and
trailing junk bytes, as ``rclpy`` subscriptions may deliver.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from robot_2r import config as cfg
from robot_2r import topics
from robot_2r.model import external_torque, impedance_control, rk4_step, target
from robot_2r.model.contact import contact_force
from robot_2r.msgtypes import typestore
from robot_2r.model.simtime import NS_PER_S



@dataclass
class Recording:
    """Per-step arrays of one run, row k at stamp ``stamps_ns[k]`` (see topics.py)."""

    stamps_ns: np.ndarray                 # (n,) int64
    q: np.ndarray                         # (n, 2) rad
    qd: np.ndarray                        # (n, 2) rad/s
    effort_applied: np.ndarray            # (n, 2) N m, over the step ending at t_k
    p_target: np.ndarray                  # (n, 2) m
    v_target: np.ndarray                  # (n, 2) m/s
    tau_command: np.ndarray               # (n, 2) N m, answering state k
    force: np.ndarray | None = None       # (n, 2) N, F of eq. 3.11 at t_k
    terms: np.ndarray | None = None       # (n, 6) N m, tau_g1, tau_g2, tau_f1, tau_f2, tau_i1, tau_i2
    contact_force: np.ndarray | None = None     # (n, 2) N at t_k
    contact_state: np.ndarray | None = None     # (n, 3) penetration, distance, in-contact flag
    external_effort: np.ndarray | None = None   # (n, 2) N m applied over the step ending at t_k
    config: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.stamps_ns)

    @property
    def has_contact(self) -> bool:
        return self.contact_force is not None


def resolved_config(scenario: str | None = None, **overrides: dict[str, Any]) -> dict:
    """The validated configuration of a scenario ('free', 'contact_wall', ...), as in a bag."""
    return cfg.load(scenario=scenario, overrides=overrides or None)


def simulate(config: dict, duration: float) -> Recording:
    """Run the closed loop of the pure model for ``duration`` s in lockstep.

    Per step k: the state (q_k, qd_k) and the target at t_k give the command tau_k; the
    contact (if ``plant.use_contact``) gives F_k from (p_k, v_k); the plant holds the
    saturated tau_k and J(q_k)^T F_k over [t_k, t_k+1].
    """
    shared, plant = config[cfg.SHARED], config['plant']
    arm = cfg.arm_parameters(shared)
    ellipse = cfg.ellipse(config['trajectory_generator'])
    gains = cfg.gains(config['impedance_controller'])
    use_contact = bool(plant['use_contact'])
    if use_contact:
        shape = cfg.contact_shape(config['contact_emulator'])
        cparams = cfg.contact_parameters(config['contact_emulator'])
    dt = shared['dt'] if 'dt' in shared else plant['dt']   # dt lives in /** (formerly plant)
    dt_ns = round(dt * NS_PER_S)
    n = int(round(duration * NS_PER_S)) // dt_ns + 1
    b = np.array(plant['friction'], dtype=float).reshape(2, 2)
    limit = np.array(plant['torque_limit'], dtype=float)
    q = np.array(plant['initial_position'], dtype=float)
    qd = np.array(plant['initial_velocity'], dtype=float)
    stamps = np.arange(n, dtype=np.int64) * dt_ns
    out = {name: np.zeros((n, 2)) for name in
           ('q', 'qd', 'effort_applied', 'p_target', 'v_target', 'tau_command', 'force',
            'contact_force', 'external_effort')}
    terms = np.zeros((n, 6))
    state = np.zeros((n, 3))
    applied = np.zeros(2)
    tau_ext = np.zeros(2)
    for k in range(n):
        sec, nsec = divmod(int(stamps[k]), NS_PER_S)
        t = sec + nsec * 1e-9
        out['q'][k], out['qd'][k] = q, qd
        out['effort_applied'][k] = applied
        out['external_effort'][k] = tau_ext
        pt, vt = target(t, ellipse)
        out['p_target'][k], out['v_target'][k] = pt, vt
        ct = impedance_control(q, qd, pt, vt, arm, gains)
        out['tau_command'][k] = ct.tau
        out['force'][k] = ct.force
        terms[k] = (*ct.tau_g, *ct.tau_f, *ct.tau_i)
        f_contact = np.zeros(2)
        if use_contact:
            res = contact_force(ct.p, ct.v, shape, cparams)
            f_contact = res.force
            state[k] = (res.penetration, res.distance, 1.0 if res.in_contact else 0.0)
        out['contact_force'][k] = f_contact
        applied = np.clip(ct.tau, -limit, limit)
        tau_ext = external_torque(q, f_contact, arm)
        q, qd = rk4_step(q, qd, applied, dt, arm, tau_ext=tau_ext, b=b,
                         substeps=int(plant['substeps']))
    rec = Recording(stamps_ns=stamps, q=out['q'], qd=out['qd'],
                    effort_applied=out['effort_applied'], p_target=out['p_target'],
                    v_target=out['v_target'], tau_command=out['tau_command'],
                    force=out['force'], terms=terms, config=config)
    if use_contact:
        rec.contact_force = out['contact_force']
        rec.contact_state = state
        rec.external_effort = out['external_effort']
    return rec


def inverse_kinematics(p: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """Joint angles (n, 2) putting point C at p (n, 2), elbow with q2 <= 0 (as the arm
    reaches the ellipse from q = 0 with the default gains)."""
    x, y = p[:, 0], p[:, 1]
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q2 = -np.arccos(np.clip(c2, -1.0, 1.0))
    q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.stack((q1, q2), axis=1)


def tracking_recording(duration: float, offset: Callable[[np.ndarray], np.ndarray], *,
                       contact: tuple[np.ndarray, np.ndarray] | None = None,
                       config: dict | None = None, dt: float = 1e-3) -> Recording:
    """A run with p = p~ + offset(t) exactly (up to rounding of the inverse kinematics).

    ``offset(t)`` maps (n,) seconds to (n, 2) metres. ``contact`` = (force (n, 2) N,
    penetration (n,) m) gives the contact topics directly; in contact where penetration > 0.
    The controller topics are those of the control law at the recorded state, so the power
    balance holds.
    """
    config = config or resolved_config('free')
    arm = cfg.arm_parameters(config[cfg.SHARED])
    ellipse = cfg.ellipse(config['trajectory_generator'])
    gains = cfg.gains(config['impedance_controller'])
    dt_ns = round(dt * NS_PER_S)
    n = int(round(duration * NS_PER_S)) // dt_ns + 1
    stamps = np.arange(n, dtype=np.int64) * dt_ns
    t = (stamps // NS_PER_S) + (stamps % NS_PER_S) * 1e-9
    pt = np.stack((ellipse.ax * np.cos(ellipse.f * t) + ellipse.bx,
                   ellipse.ay * np.sin(ellipse.f * t) + ellipse.by), axis=1)
    vt = np.stack((-ellipse.ax * ellipse.f * np.sin(ellipse.f * t),
                   ellipse.ay * ellipse.f * np.cos(ellipse.f * t)), axis=1)
    q = inverse_kinematics(pt + offset(t), arm.l1, arm.l2)
    qd = np.gradient(q, dt, axis=0)
    tau = np.zeros((n, 2))
    force = np.zeros((n, 2))
    terms = np.zeros((n, 6))
    for k in range(n):
        ct = impedance_control(q[k], qd[k], pt[k], vt[k], arm, gains)
        tau[k], force[k] = ct.tau, ct.force
        terms[k] = (*ct.tau_g, *ct.tau_f, *ct.tau_i)
    applied = np.vstack((np.zeros((1, 2)), tau[:-1]))
    rec = Recording(stamps_ns=stamps, q=q, qd=qd, effort_applied=applied, p_target=pt,
                    v_target=vt, tau_command=tau, force=force, terms=terms, config=config)
    if contact is not None:
        fc, pen = contact
        rec.contact_force = np.asarray(fc, dtype=float)
        pen = np.asarray(pen, dtype=float)
        rec.contact_state = np.stack((pen, -pen, (pen > 0).astype(float)), axis=1)
        ext = np.array([external_torque(q[k], rec.contact_force[k], arm) for k in range(n)])
        rec.external_effort = np.vstack((np.zeros((1, 2)), ext[:-1]))
    return rec


# Writing ---------------------------------------------------------------------------------

def _padding_positions(store, raw: bytes, msgtype: str) -> list[int]:
    """Byte positions of ``raw`` whose value does not change the deserialised message:
    the CDR alignment padding (found by perturbing each zero byte, not by layout rules)."""
    ref = store.deserialize_cdr(raw, msgtype)
    found = []
    for pos in range(4, len(raw)):
        if raw[pos] != 0:
            continue
        trial = bytearray(raw)
        trial[pos] = 0xA5
        try:
            msg = store.deserialize_cdr(bytes(trial), msgtype)
        except Exception:  # noqa: BLE001 - a structural byte
            continue
        if _same(msg, ref):
            found.append(pos)
    return found


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(np.asarray(a), np.asarray(b))
    if hasattr(a, '__dataclass_fields__'):
        return all(_same(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


class _Dirtier:
    """Junk in CDR padding and 0..7 trailing junk bytes, deterministic per message."""

    def __init__(self, store, seed: int = 7) -> None:
        self.store = store
        self.rng = np.random.default_rng(seed)
        self.padding: dict[tuple[str, int], np.ndarray] = {}

    def __call__(self, raw: bytes, msgtype: str) -> bytes:
        key = (msgtype, len(raw))
        if key not in self.padding:
            self.padding[key] = np.array(_padding_positions(self.store, raw, msgtype), dtype=int)
        pos = self.padding[key]
        buf = np.frombuffer(raw, dtype=np.uint8).copy()
        buf[pos] = self.rng.integers(1, 256, size=len(pos))
        tail = self.rng.integers(0, 256, size=int(self.rng.integers(0, 8)))
        return buf.tobytes() + tail.astype(np.uint8).tobytes()


def write_bag(path: str | Path, rec: Recording, *, dirty: bool = False,
              with_config: bool = True, diagnostics: bool = True, markers: bool = True,
              drop: dict[str, list[int]] | None = None) -> Path:
    """Write ``rec`` as the bag recorder does; return the bag folder.

    ``dirty``: junk padding and trailing bytes. ``drop``: {topic: [step indices]} of
    messages to leave out (a recorder that lost them).
    """
    path = Path(path)
    store = typestore()
    T = store.types
    Time = T['builtin_interfaces/msg/Time']
    Header = T['std_msgs/msg/Header']
    JointState = T['sensor_msgs/msg/JointState']
    Vector3 = T['geometry_msgs/msg/Vector3']
    Point = T['geometry_msgs/msg/Point']
    Quaternion = T['geometry_msgs/msg/Quaternion']
    Pose = T['geometry_msgs/msg/Pose']
    Twist = T['geometry_msgs/msg/Twist']
    Wrench = T['geometry_msgs/msg/Wrench']
    dirtier = _Dirtier(store) if dirty else None
    drop = {topic: set(idx) for topic, idx in (drop or {}).items()}
    zero3 = Vector3(x=0.0, y=0.0, z=0.0)
    ident = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
    names = list(topics.JOINT_NAMES)
    term_names = list(topics.TERM_NAMES)

    step_topics = list(topics.STEP_TOPICS_CORE)
    if diagnostics and rec.force is not None:
        step_topics += list(topics.STEP_TOPICS_DIAGNOSTICS)
    if rec.has_contact:
        step_topics += list(topics.STEP_TOPICS_CONTACT)

    def header(stamp: Any) -> Any:
        return Header(stamp=stamp, frame_id=topics.BASE_FRAME)

    def joint_state(stamp, position, velocity, effort, joint_names=names):
        return JointState(header=Header(stamp=stamp, frame_id=''), name=joint_names,
                          position=np.asarray(position, dtype=float),
                          velocity=np.asarray(velocity, dtype=float),
                          effort=np.asarray(effort, dtype=float))

    empty = np.zeros(0)
    builders: dict[str, Callable[[int, Any], Any]] = {
        topics.CLOCK: lambda k, s: T['rosgraph_msgs/msg/Clock'](clock=s),
        topics.JOINT_STATES: lambda k, s: joint_state(s, rec.q[k], rec.qd[k], rec.effort_applied[k]),
        topics.TARGET_POSE: lambda k, s: T['geometry_msgs/msg/PoseStamped'](
            header=header(s), pose=Pose(position=Point(x=float(rec.p_target[k, 0]),
                                                       y=float(rec.p_target[k, 1]), z=0.0),
                                        orientation=ident)),
        topics.TARGET_TWIST: lambda k, s: T['geometry_msgs/msg/TwistStamped'](
            header=header(s), twist=Twist(linear=Vector3(x=float(rec.v_target[k, 0]),
                                                         y=float(rec.v_target[k, 1]), z=0.0),
                                          angular=zero3)),
        topics.EFFORT_COMMAND: lambda k, s: joint_state(s, empty, empty, rec.tau_command[k]),
        topics.CONTROLLER_FORCE: lambda k, s: T['geometry_msgs/msg/WrenchStamped'](
            header=header(s), wrench=Wrench(force=Vector3(x=float(rec.force[k, 0]),
                                                          y=float(rec.force[k, 1]), z=0.0),
                                            torque=zero3)),
        topics.CONTROLLER_TERMS: lambda k, s: joint_state(s, empty, empty, rec.terms[k],
                                                          term_names),
        topics.CONTACT_WRENCH: lambda k, s: T['geometry_msgs/msg/WrenchStamped'](
            header=header(s), wrench=Wrench(force=Vector3(x=float(rec.contact_force[k, 0]),
                                                          y=float(rec.contact_force[k, 1]),
                                                          z=0.0), torque=zero3)),
        topics.CONTACT_STATE: lambda k, s: T['geometry_msgs/msg/Vector3Stamped'](
            header=header(s), vector=Vector3(x=float(rec.contact_state[k, 0]),
                                             y=float(rec.contact_state[k, 1]),
                                             z=float(rec.contact_state[k, 2]))),
        topics.EXTERNAL_EFFORT: lambda k, s: joint_state(s, empty, empty, rec.external_effort[k]),
    }
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        if with_config and rec.config:
            writer.set_custom_data(topics.BAG_CONFIG_KEY, json.dumps(rec.config, sort_keys=True))
        conns = {topic: writer.add_connection(topic, topics.TYPES[topic], typestore=store)
                 for topic in step_topics}
        if markers and rec.has_contact:
            conns[topics.CONTACT_MARKERS] = writer.add_connection(
                topics.CONTACT_MARKERS, topics.TYPES[topics.CONTACT_MARKERS], typestore=store)
            stamp0 = Time(sec=int(rec.stamps_ns[0] // NS_PER_S), nanosec=int(rec.stamps_ns[0] % NS_PER_S))
            writer.write(conns[topics.CONTACT_MARKERS], int(rec.stamps_ns[0]),
                         store.serialize_cdr(_marker_array(store, stamp0, rec.config),
                                             topics.TYPES[topics.CONTACT_MARKERS]))
        serialize = store.serialize_cdr
        for k in range(rec.n):
            ns = int(rec.stamps_ns[k])
            stamp = Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)
            for topic in step_topics:
                if k in drop.get(topic, ()):
                    continue
                msgtype = topics.TYPES[topic]
                raw = serialize(builders[topic](k, stamp), msgtype)
                if dirtier is not None:
                    raw = dirtier(bytes(raw), msgtype)
                writer.write(conns[topic], ns, raw)
    return path


def _marker_array(store, stamp, config: dict) -> Any:
    """A one-marker MarkerArray of the object (the analysis only counts it)."""
    T = store.types
    fields_ = _zero(store, 'visualization_msgs/msg/Marker')
    fields_.update(
        header=T['std_msgs/msg/Header'](stamp=stamp, frame_id=topics.BASE_FRAME),
        ns='contact', id=0, type=1, action=0,
        scale=T['geometry_msgs/msg/Vector3'](x=0.2, y=0.2, z=0.01),
        color=T['std_msgs/msg/ColorRGBA'](r=0.5, g=0.5, b=0.5, a=1.0))
    return T['visualization_msgs/msg/MarkerArray'](markers=[T['visualization_msgs/msg/Marker'](**fields_)])


def _zero(store, msgtype: str) -> dict[str, Any]:
    """Zero values of every field of ``msgtype``, by the typestore's field definitions."""
    return {name: _zero_value(store, desc) for name, desc in store.fielddefs[msgtype][1]}


def _zero_value(store, desc) -> Any:
    kind, detail = int(desc[0]), desc[1]
    if kind == 1:                       # base type: (name, string bound)
        typ = detail[0]
        return '' if typ == 'string' else False if typ == 'bool' else \
            0.0 if typ.startswith('float') else 0
    if kind == 2:                       # nested message
        return store.types[detail](**_zero(store, detail))
    inner, count = detail               # 3: array of count, 4: sequence
    n = count if kind == 3 else 0
    if int(inner[0]) == 1 and inner[1][0] not in ('string', 'bool'):
        return np.zeros(n, dtype=np.dtype(inner[1][0]))
    return [_zero_value(store, inner) for _ in range(n)]


def with_offset_config(config: dict, **changes: dict[str, Any]) -> dict:
    """A copy of ``config`` with {node: {param: value}} ``changes`` applied."""
    out = {node: dict(values) for node, values in config.items()}
    for node, values in changes.items():
        out.setdefault(node, {}).update(values)
    return out


__all__ = ['Recording', 'resolved_config', 'simulate', 'tracking_recording', 'write_bag',
           'inverse_kinematics', 'with_offset_config']
