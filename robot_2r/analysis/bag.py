"""Read one robot_2r bag into numpy arrays, with no ROS running (docs/design.md section 8).

:func:`load_run` opens a rosbag2 bag (the folder, or its ``.mcap`` file) with
``rosbags.highlevel.AnyReader``, collects the raw CDR bytes of every topic in one pass and
decodes each topic as a whole (:mod:`robot_2r.analysis.cdr`), then puts every step topic
on the step grid: the stamps of ``/joint_states``. Row k of every array is the message
stamped t_k; a step a topic lacks is NaN there (and counted in :attr:`TopicInfo.missing`).

What row k holds (topics.py, the recorder's contract):

* ``q``, ``qd`` -- the state at t_k; ``effort_applied`` the actuator torque applied over the
  step that *ended* at t_k (zeros at t_0).
* ``p_target``, ``v_target`` -- p~(t_k), v~(t_k); ``tau_command`` the total torque answering
  the state t_k; ``force`` F of eq. 3.11 and ``terms`` (tau_g, tau_f, tau_i) at t_k.
* ``contact_force`` -- the object's force on C at t_k, ``contact_state`` (penetration,
  signed distance, in-contact flag) at t_k; ``external_effort`` J^T F the plant applied
  over the step that *ended* at t_k, i.e. ``external_effort[k + 1]`` answers
  ``contact_force[k]``.

The run's configuration comes from the bag's ``custom_data`` (``topics.BAG_CONFIG_KEY``),
layered on the defaults (``config/robot_2r.yaml``); ``Run.config_source`` says which.
"""
from __future__ import annotations

import array
import json
import math
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from robot_2r import config as _config
from robot_2r import topics
from robot_2r.analysis import cdr
from robot_2r.errors import Robot2RError
from robot_2r.mcap_writer import MAGIC
from robot_2r.model.contact import signed_distance_floats
from robot_2r.model.simtime import NS_PER_S
from robot_2r.msgtypes import topic_types, typestore

_STEP_TOPICS = topics.STEP_TOPICS_CORE + topics.STEP_TOPICS_DIAGNOSTICS + topics.STEP_TOPICS_CONTACT


@dataclass(frozen=True)
class TopicInfo:
    """What the bag held on one topic."""

    msgtype: str
    count: int                 # messages in the bag
    decoded: str = ''          # 'vectorised', 'typestore' or '' (not decoded)
    missing: int = 0           # grid steps without a message of this topic
    off_grid: int = 0          # messages whose stamp is no /joint_states stamp (dropped)
    duplicates: int = 0        # further messages with an already seen stamp (dropped)
    stamp_mismatch: int = 0    # messages whose bag timestamp differs from their stamp


@dataclass
class Run:
    """One recorded run as arrays on the step grid (see the module docstring)."""

    path: Path
    stamp_ns: np.ndarray                      # (n,) int64, the /joint_states stamps
    t: np.ndarray                             # (n,) s, sec + nanosec * 1e-9
    q: np.ndarray                             # (n, 2) rad
    qd: np.ndarray                            # (n, 2) rad/s
    effort_applied: np.ndarray                # (n, 2) N m, over the step ending at t_k
    p_target: np.ndarray                      # (n, 2) m
    v_target: np.ndarray                      # (n, 2) m/s
    tau_command: np.ndarray                   # (n, 2) N m
    force: np.ndarray | None                  # (n, 2) N, F of eq. 3.11
    terms: np.ndarray | None                  # (n, 6) N m, topics.TERM_NAMES order
    contact_force: np.ndarray | None          # (n, 2) N
    contact_state: np.ndarray | None          # (n, 3) penetration m, distance m, flag
    external_effort: np.ndarray | None        # (n, 2) N m, over the step ending at t_k
    config: dict[str, dict[str, Any]]
    config_source: str                        # 'bag' or 'defaults'
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    clock_ns: np.ndarray | None = None        # (m,) int64 /clock values
    recomputed: tuple[str, ...] = ()          # fields derived from q, not read from the bag
    nodes: tuple[str, ...] | None = None      # the suite's nodes that ran, when the bag says
    # live changes, in order: {node, name, old, new, step, stamp_ns, t (s)} (nodes/live.py)
    parameter_changes: list[dict[str, Any]] = field(default_factory=list)

    # -- derived views -------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.path.name

    @property
    def n(self) -> int:
        return len(self.stamp_ns)

    @property
    def dt(self) -> float:
        """Step (s): the median spacing of the stamps (exact ns), else the configured dt."""
        if self.n > 1:
            return float(np.median(np.diff(self.stamp_ns))) / NS_PER_S
        for section in (_config.SHARED, 'plant'):   # dt moved from plant to /**
            dt = self.config.get(section, {}).get('dt')
            if isinstance(dt, (int, float)) and dt > 0:
                return float(dt)
        return 0.0

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.n else 0.0

    @property
    def has_contact(self) -> bool:
        """True when the bag carries the contact topics (a contact run)."""
        return self.contact_force is not None or self.contact_state is not None

    def _term(self, i: int) -> np.ndarray | None:
        return None if self.terms is None else self.terms[:, 2 * i:2 * i + 2]

    @property
    def tau_g(self) -> np.ndarray | None:
        return self._term(0)

    @property
    def tau_f(self) -> np.ndarray | None:
        return self._term(1)

    @property
    def tau_i(self) -> np.ndarray | None:
        return self._term(2)

    @property
    def in_contact(self) -> np.ndarray | None:
        """(n,) bool: the contact state's flag, else a non-zero contact force."""
        if self.contact_state is not None:
            return self.contact_state[:, 2] > 0.5
        if self.contact_force is not None:
            return np.hypot(self.contact_force[:, 0], self.contact_force[:, 1]) > 0.0
        return None

    @property
    def arm(self):
        return _config.arm_parameters(self.config[_config.SHARED])

    @property
    def ellipse(self):
        return _config.ellipse(self.config['trajectory_generator'])

    @property
    def gains(self):
        return _config.gains(self.config['impedance_controller'])

    @property
    def object_replaced(self) -> bool:
        """Whether the contact object was not the suite's contact_emulator, so the configured
        object says nothing about the run (a node of the user's answered /contact/wrench).
        The bag says so by the nodes it lists (robot-2r-sim records them with the run's
        configuration); a bag that lists none by the emulator's latched /contact/markers,
        which only the suite's emulator publishes."""
        if not self.has_contact:
            return False
        if self.nodes is not None:
            return 'contact_emulator' not in self.nodes
        markers = self.topics.get(topics.CONTACT_MARKERS)
        return markers is None or markers.count == 0

    @property
    def shape(self):
        """The contact object from the configuration; None for a free run or one whose
        contact node was not the suite's (:attr:`object_replaced`)."""
        if not self.has_contact or self.object_replaced:
            return None
        return _config.contact_shape(self.config['contact_emulator'])


# -- configuration ------------------------------------------------------------------------

def default_config() -> dict[str, dict[str, Any]]:
    """config/robot_2r.yaml over the schema defaults (the fallback for a bag without one)."""
    try:
        return _config.load()
    except Robot2RError:
        return _config.defaults()


def custom_data(reader: Any, path: Path) -> dict[str, str]:
    """The bag's metadata custom_data (from an open reader, else from metadata.yaml); {}
    when there is none."""
    for sub in getattr(reader, 'readers', ()):
        meta = getattr(getattr(sub, 'storage', None), 'metadata', None)
        custom = getattr(meta, 'custom', None)
        if custom:
            return dict(custom)
    meta_file = path / 'metadata.yaml'
    if meta_file.is_file():
        try:
            info = yaml.safe_load(meta_file.read_text())['rosbag2_bagfile_information']
            return dict(info.get('custom_data') or {})
        except (yaml.YAMLError, KeyError, TypeError, AttributeError):
            return {}
    return {}


def config_from_custom(custom: dict[str, str]) -> tuple[dict[str, dict[str, Any]], str]:
    """The run configuration a bag's custom_data holds, layered on the defaults, and where
    it came from: 'bag', or 'defaults' when the bag holds none (or an unreadable one)."""
    base = default_config()
    text = custom.get(topics.BAG_CONFIG_KEY)
    if not text:
        return base, 'defaults'
    try:
        stored = json.loads(text)
    except json.JSONDecodeError:
        return base, 'defaults'
    if not isinstance(stored, dict):
        return base, 'defaults'
    layer = {}
    for node, values in stored.items():
        if isinstance(values, dict):
            key = node if node == _config.SHARED else str(node).lstrip('/')
            layer[key] = values
    return _config.merge(base, layer), 'bag'


def nodes_from_custom(custom: dict[str, str]) -> tuple[str, ...] | None:
    """The suite's nodes that ran, as the bag's configuration lists them (``nodes``), or
    None when it lists none (a bag of an older robot-2r-sim, or of nodes started by hand)."""
    try:
        nodes = json.loads(custom.get(topics.BAG_CONFIG_KEY) or '{}').get('nodes')
    except (json.JSONDecodeError, AttributeError):
        return None
    return tuple(str(n) for n in nodes) if isinstance(nodes, list) else None


# -- reading ------------------------------------------------------------------------------

def bag_folder(path: Path) -> Path:
    """The bag folder (or lone .mcap file) ``path`` names; Robot2RError if it is neither."""
    if not path.exists():
        raise Robot2RError(f'{path}: no such file or directory')
    if path.is_file():
        if path.suffix == '.mcap' and (path.parent / 'metadata.yaml').is_file():
            return path.parent
        if path.suffix == '.mcap':
            return path
        raise Robot2RError(f'{path}: not a rosbag2 bag (expected a bag folder or .mcap file)')
    if not (path / 'metadata.yaml').is_file():
        if any(path.glob('*.mcap')):
            raise Robot2RError(f'{path}: not a closed bag (no metadata.yaml; if its recorder was killed, '
                               f'robot-2r-recover {path} rebuilds it from its complete chunks)')
        raise Robot2RError(f'{path}: not a rosbag2 bag (no metadata.yaml)')
    return path


def lenient_deserializer(store: Any):
    """The typestore's CDR deserialiser, tolerating a buffer longer than the message."""
    from rosbags.serde import SerdeError

    def deserialize(raw: bytes, msgtype: str) -> Any:
        try:
            return store.deserialize_cdr(raw, msgtype)
        except SerdeError as err:
            if 'size mismatch' not in str(err) or bytes(raw[:2]) not in (b'\x00\x00', b'\x00\x01'):
                raise
            msgdef = store.get_msgdef(msgtype)
            func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
            return func(raw[4:], 0, msgdef.cls, store)[0]
    return deserialize


def _read_decoded(path: Path) -> tuple[dict[str, str], dict[str, cdr.Decoded], dict[str, np.ndarray],
                                       dict[str, int], dict[str, str]]:
    """One pass over the bag: each wanted topic decoded into arrays as it is read (a chunk
    of raw messages at a time, see cdr.TopicDecoder), and its bag timestamps."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            custom = custom_data(reader, path)
            decoded = _decode(path, reader.connections, lambda wanted: reader.messages(connections=wanted),
                              lenient_deserializer(reader.typestore))
            return (custom, *decoded)
    except (AnyReaderError, ReaderError) as err:
        raise unreadable(path, err) from err
    except (OSError, ValueError, KeyError, IndexError, TypeError, EOFError, AssertionError,
            struct.error) as err:
        # A damaged file surfaces from deep inside the reader as any of these.
        raise unreadable(path, err, named=True) from err


def recoverable(folder: Path) -> bool:
    """Whether robot-2r-recover can rebuild the bag in ``folder``: it holds one .mcap file
    and that file was cut short (it does not end with the MCAP magic, as a closed one does).
    Not for a bag whose metadata.yaml alone is damaged, or whose .mcap is missing."""
    files = list(folder.glob('*.mcap'))
    if len(files) != 1:
        return False
    try:
        with open(files[0], 'rb') as f:
            size = f.seek(0, os.SEEK_END)
            f.seek(max(0, size - len(MAGIC)))
            return size < 2 * len(MAGIC) or f.read() != MAGIC
    except OSError:
        return False


def _decode(path: Path, connections, messages, deserialize, *, batches=None
            ) -> tuple[dict[str, cdr.Decoded], dict[str, np.ndarray], dict[str, int], dict[str, str]]:
    """Each wanted topic of ``connections`` (a reader's: ``id``, ``topic``, ``msgtype``,
    ``msgcount``) decoded from ``messages(wanted)`` ((connection, timestamp, bytes), each
    topic's in bag order), its bag timestamps, every topic's count and type: what a bag's
    file and a recording in memory (robot_2r.memory_bag) both go through. ``batches``, given,
    is used instead of ``messages``: ``batches(wanted)`` gives (connection, timestamps,
    messages' bytes) a connection at a time (a recording in memory), each topic's messages
    in the same order, so the same decoding."""
    msgtypes = topic_types(connections)   # a topic's first connection
    counts: dict[str, int] = {}
    for conn in connections:
        counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
    # A connection of another type than its topic's is not decoded as that type.
    wanted = [c for c in connections if c.topic in topics.TYPES
              and c.msgtype == msgtypes[c.topic] and c.msgtype in cdr.SUPPORTED_TYPES]
    decoders = {c.topic: cdr.TopicDecoder(c.msgtype, deserialize, expected=counts[c.topic])
                for c in wanted}
    stamps = {c.topic: array.array('q') for c in wanted}
    current = ''
    try:
        if batches is not None:
            for conn, timestamps, raws in batches(wanted):
                current = conn.topic
                decoders[current].extend(raws)
                stamps[current].extend(timestamps)
        else:
            add_raw = {c.id: decoders[c.topic].add for c in wanted}
            add_ts = {c.id: stamps[c.topic].append for c in wanted}
            for conn, timestamp, raw in messages(wanted):
                current = conn.topic
                add_raw[conn.id](raw)
                add_ts[conn.id](timestamp)
        decoded = {}
        for current, decoder in decoders.items():
            counts[current] = decoder.count
            if decoder.count:  # a topic that never got a message: nothing to place
                decoded[current] = decoder.result()
    except cdr.DecodeError as err:
        raise Robot2RError(f'{path}: {current}: cannot decode {msgtypes[current]}: {err}') from err
    return decoded, {t: np.frombuffer(a, dtype=np.int64) for t, a in stamps.items()}, counts, msgtypes


def unreadable(path: Path, err: BaseException, *, named: bool = False) -> Robot2RError:
    """The one-line error for a bag no reader opens; it names the command that rebuilds the
    bag (robot_2r.recover) where that can help: a cut-short mcap (:func:`recoverable`)."""
    what = f'{type(err).__name__}: ' if named else ''
    folder = path if path.is_dir() else path.parent
    hint = (f' (its mcap was cut short: robot-2r-recover {folder} rebuilds it from its complete chunks)'
            if recoverable(folder) else '')
    return Robot2RError(f'{path}: cannot read bag: {what}{first_error_line(err)}{hint}')


def read_parameter_changes(path: Path) -> list[dict[str, Any]]:
    """The live parameter changes recorded on /robot_2r/parameter_changes (JSON records,
    nodes/live.py), ordered by the step they applied from."""
    from rosbags.highlevel import AnyReader
    with AnyReader([path], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == topics.PARAMETER_CHANGES]
        return _parameter_changes(reader.messages(connections=conns), reader.deserialize)


def _parameter_changes(messages, deserialize) -> list[dict[str, Any]]:
    out = []
    for conn, _ts, raw in messages:
        try:
            out.append(json.loads(deserialize(raw, conn.msgtype).data))
        except (ValueError, AttributeError):
            continue   # not one of ours
    return sorted(out, key=lambda c: (c.get('stamp_ns', 0), c.get('node', ''), c.get('name', '')))


def first_error_line(err: BaseException) -> str:
    """An exception's first line, for one-line error messages."""
    lines = str(err).strip().splitlines()
    return lines[0].rstrip(':') if lines else type(err).__name__


def _columns(decoded: cdr.Decoded, block: str, names: tuple[str, ...], topic: str,
             path: Path) -> np.ndarray:
    """The (n, len(names)) columns of a JointState block, by joint name."""
    have = decoded.strings.get('name', [])
    values = decoded.blocks.get(block)
    out = np.full((decoded.n, len(names)), np.nan)
    if values is None or values.shape[1] == 0:
        return out
    for j, name in enumerate(names):
        if name in have and have.index(name) < values.shape[1]:
            out[:, j] = values[:, have.index(name)]
        elif not have and j < values.shape[1]:
            out[:, j] = values[:, j]   # unnamed: positional
    if np.isnan(out).all() and decoded.n:
        raise Robot2RError(f'{path}: {topic}: expected names {", ".join(names)}, '
                           f'got {", ".join(have) or "none"}')
    return out


def _on_grid(grid: np.ndarray, stamps: np.ndarray,
             values: np.ndarray) -> tuple[np.ndarray, dict[str, int]]:
    """Rows of ``values`` placed at their stamps' grid indices (the first message of a step
    wins); NaN where none arrived."""
    out = np.full((len(grid),) + values.shape[1:], np.nan)
    idx = np.searchsorted(grid, stamps)
    ok = idx < len(grid)
    ok[ok] = grid[idx[ok]] == stamps[ok]
    sel = np.nonzero(ok)[0]
    rows, first = np.unique(idx[sel], return_index=True)
    out[rows] = values[sel[first]]
    return out, {'off_grid': int((~ok).sum()), 'duplicates': int(sel.size - rows.size),
                 'missing': int(len(grid) - rows.size)}


def _vector2(block: str):
    return lambda d, path: d.blocks[block][:, :2]


def _efforts(topic: str, names):
    return lambda d, path: _columns(d, 'effort', names, topic, path)


# Each decoded topic's arrays on the run's grid: (topic, Run field, the values of a decoded topic).
_PLACED = (
    (topics.TARGET_POSE, 'p_target', _vector2('position')),
    (topics.TARGET_TWIST, 'v_target', _vector2('linear')),
    (topics.EFFORT_COMMAND, 'tau_command', _efforts(topics.EFFORT_COMMAND, topics.JOINT_NAMES)),
    (topics.CONTROLLER_FORCE, 'force', _vector2('force')),
    (topics.CONTROLLER_TERMS, 'terms', _efforts(topics.CONTROLLER_TERMS, topics.TERM_NAMES)),
    (topics.CONTACT_WRENCH, 'contact_force', _vector2('force')),
    (topics.CONTACT_STATE, 'contact_state', lambda d, path: d.blocks['vector']),
    (topics.EXTERNAL_EFFORT, 'external_effort', _efforts(topics.EXTERNAL_EFFORT, topics.JOINT_NAMES)),
)


def load_run(path: str | Path) -> Run:
    """Read the bag at ``path`` (a rosbag2 folder or its .mcap file) into a :class:`Run`.

    Raises Robot2RError (one line, naming the path) if it is missing, not a bag, unreadable
    or holds no ``/joint_states``.
    """
    path = Path(path)
    folder = bag_folder(path)
    custom, decoded, bag_ts, counts, msgtypes = _read_decoded(folder)
    return _make_run(path, custom, decoded, bag_ts, counts, msgtypes, lambda: read_parameter_changes(folder))


_STORES: dict = {}


def _memory_store(types):
    """The typestore load_memory decodes ``types`` (message type names) with, made once a
    process for each set of types (its compiled deserialisers with it; a bag's reader gets
    one of its own)."""
    key = frozenset(types)
    if key not in _STORES:
        _STORES[key] = typestore(key)
    return _STORES[key]


def load_memory(bag) -> Run:
    """The :class:`Run` of a recording kept in memory (a :class:`robot_2r.memory_bag.MemoryBag`):
    what :func:`load_run` gives for the bag file the same recording writes, through the same
    decoding and placing (``Run.path`` is the bag folder the recording stands for)."""
    path = Path(bag.path)
    conns = bag.connections
    store = _memory_store(c.msgtype for c in conns)
    decoded, bag_ts, counts, msgtypes = _decode(path, conns, bag.messages, lenient_deserializer(store),
                                                batches=bag.batches)

    def changes() -> list[dict[str, Any]]:
        wanted = [c for c in conns if c.topic == topics.PARAMETER_CHANGES]
        return _parameter_changes(bag.messages(wanted), store.deserialize_cdr)
    return _make_run(path, bag.custom, decoded, bag_ts, counts, msgtypes, changes)


def _make_run(path: Path, custom, decoded, bag_ts, counts, msgtypes, parameter_changes) -> Run:
    """The Run of a bag's decoded topics (load_run, load_memory)."""
    if topics.JOINT_STATES not in decoded:
        raise Robot2RError(f'{path}: no {topics.JOINT_STATES} messages: not a robot_2r run')
    config, source = config_from_custom(custom)
    grid = np.unique(decoded[topics.JOINT_STATES].stamp_ns)
    info: dict[str, TopicInfo] = {}
    arrays = _place_topics(path, grid, decoded, bag_ts, counts, msgtypes, info)
    clock_ns = _clock_info(grid, decoded, bag_ts, counts, msgtypes, info)
    for topic, msgtype in msgtypes.items():
        info.setdefault(topic, TopicInfo(msgtype, counts.get(topic, 0)))
    nan2 = np.full((len(grid), 2), np.nan)
    t = (grid // NS_PER_S).astype(np.float64) + (grid % NS_PER_S) * 1e-9
    st = arrays['state']
    run = Run(path=path, stamp_ns=grid, t=t, q=st[:, 0:2], qd=st[:, 2:4],
              effort_applied=st[:, 4:6],
              p_target=arrays.get('p_target', nan2), v_target=arrays.get('v_target', nan2.copy()),
              tau_command=arrays.get('tau_command', nan2.copy()),
              force=arrays.get('force'), terms=arrays.get('terms'),
              contact_force=arrays.get('contact_force'),
              contact_state=arrays.get('contact_state'),
              external_effort=arrays.get('external_effort'),
              config=config, config_source=source, nodes=nodes_from_custom(custom),
              topics=dict(sorted(info.items())), clock_ns=clock_ns)
    if topics.PARAMETER_CHANGES in msgtypes:
        run.parameter_changes = parameter_changes()
    if run.contact_state is None and run.contact_force is not None and run.shape is not None:
        # a lean run (robot-2r-sim --no-diagnostics) did not record /contact/state
        run.contact_state = contact_state_from_q(run.q, run.arm, run.shape)
        run.recomputed += ('contact_state',)
    return run


def _place_topics(path, grid, decoded, bag_ts, counts, msgtypes, info) -> dict[str, np.ndarray]:
    """The decoded topics' arrays on the grid of /joint_states stamps (each topic's decoded
    arrays let go once placed), with each topic's TopicInfo filled in ``info``."""
    arrays: dict[str, np.ndarray] = {}

    def place(topic: str, key: str, values: np.ndarray) -> None:
        d = decoded.pop(topic)
        arrays[key], stats = _on_grid(grid, d.stamp_ns, values)
        ts = np.asarray(bag_ts.pop(topic), dtype=np.int64)
        info[topic] = TopicInfo(msgtypes[topic], counts[topic],
                                'vectorised' if d.fast else 'typestore',
                                stamp_mismatch=int((ts != d.stamp_ns).sum()), **stats)

    js = decoded[topics.JOINT_STATES]
    place(topics.JOINT_STATES, 'state', np.concatenate(
        [_columns(js, b, topics.JOINT_NAMES, topics.JOINT_STATES, path) for b in ('position', 'velocity', 'effort')],
        axis=1))
    del js
    for topic, key, values in _PLACED:
        if topic in decoded:
            place(topic, key, values(decoded[topic], path))
    return arrays


def _clock_info(grid, decoded, bag_ts, counts, msgtypes, info):
    """/clock's stamps (None without it) and its TopicInfo: how many grid steps it lacks."""
    if topics.CLOCK not in decoded:
        return None
    clock = decoded[topics.CLOCK]
    ts = np.asarray(bag_ts[topics.CLOCK], dtype=np.int64)
    info[topics.CLOCK] = TopicInfo(msgtypes[topics.CLOCK], counts[topics.CLOCK],
                                   'vectorised' if clock.fast else 'typestore',
                                   missing=int(np.setdiff1d(grid, clock.stamp_ns).size),
                                   stamp_mismatch=int((ts != clock.stamp_ns).sum()))
    return clock.stamp_ns


def contact_state_from_q(q: np.ndarray, arm, shape) -> np.ndarray:
    """(n, 3) penetration (m), signed distance (m), in-contact flag of point C at each q,
    as the contact emulator publishes them on /contact/state (contact_force: in contact
    when the distance is <= 0). C is FK(q) (eq. 3.1) in floats, as
    :func:`robot_2r.model.arm.forward_kinematics` computes it: the same bits."""
    out = np.empty((len(q), 3))
    l1, l2 = arm.l1, arm.l2
    cos, sin = math.cos, math.sin
    for k, (q1, q2) in enumerate(np.asarray(q, dtype=float).tolist()):
        q12 = q1 + q2
        d = signed_distance_floats(l1 * cos(q1) + l2 * cos(q12), l1 * sin(q1) + l2 * sin(q12), shape)[0]
        out[k] = (-d if d <= 0.0 else 0.0, d, 1.0 if d <= 0.0 else 0.0)
    return out


def seconds(ns: int) -> float:
    """Seconds of an integer-ns stamp the way a ROS stamp is read (sec + nanosec * 1e-9)."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    return sec + nsec * 1e-9


__all__ = ['Run', 'TopicInfo', 'load_run', 'load_memory', 'default_config', 'seconds', 'contact_state_from_q',
           'bag_folder', 'custom_data', 'config_from_custom', 'first_error_line', 'lenient_deserializer',
           'nodes_from_custom', 'unreadable']
