"""The suite's nodes started by hand, one process each, as a user would from four shells.

Shared by ``test/test_standalone.py``, ``test/test_hosts.py`` and
``benchmarks/bench_hosts.py`` (one copy): each node is its console script with only
``--ros-args --params-file config/robot_2r.yaml`` (plus scenario files, ``-p
plant:duration:=D`` and the recorder's bag path), started in the recommended order
(recorder, trajectory generator, controller, contact emulator, plant last), each expected to
end by itself. :class:`TwoHosts` makes two network namespaces joined by a veth pair (two
"hosts" on TEST-NET-1), so that the same nodes can be split over them, DDS over UDPv4 only.

    with DomainLock(use_env=False) as lock:
        run = run_by_hand('free', 0.5, bag=tmp / 'bag', workdir=tmp, domain_id=lock.domain_id)
    assert run.returncodes == {...: 0}
"""
from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ['REPO', 'START_ORDER', 'Run', 'TwoHosts', 'bag_differences', 'node_command',
           'run_by_hand', 'run_two_hosts', 'two_hosts_environment', 'two_hosts_skip_reason']

REPO = Path(__file__).resolve().parents[2]
START_ORDER = ('bag_recorder', 'trajectory_generator', 'impedance_controller', 'contact_emulator',
               'plant')
SCENARIO_FILES = {'free': (), 'contact_wall': ('contact_wall.yaml',)}
SCENARIO_NODES = {'free': ('bag_recorder', 'trajectory_generator', 'impedance_controller', 'plant'),
                  'contact_wall': START_ORDER}


def _script(name: str, bin_dir: Path | None = None) -> str:
    """The console script ``name``: in ``bin_dir`` if given (only there), else next to this
    Python (the venv's bin), else on PATH."""
    local = Path(bin_dir or Path(sys.executable).parent) / name
    found = str(local) if local.exists() else None if bin_dir else shutil.which(name)
    if found is None:
        raise FileNotFoundError(f'console script {name!r} not found in {local.parent}'
                                + ('' if bin_dir else ' nor on PATH'))
    return found


def node_command(name: str, scenario: str = 'free', *, duration: float | None = None,
                 bag: Path | str | None = None, bin_dir: Path | None = None) -> list[str]:
    """Argv of node ``name`` started by hand: only the shipped parameter file(s), and the
    node-specific overrides ``-p plant:duration:=D`` and ``-p bag_recorder:bag_path:=DIR``;
    the console script of ``bin_dir`` (another environment's, say) if given."""
    argv = [_script(name, bin_dir), '--ros-args', '--params-file', str(REPO / 'config' / 'robot_2r.yaml')]
    for extra in SCENARIO_FILES[scenario]:
        argv += ['--params-file', str(REPO / 'config' / extra)]
    if name == 'plant' and duration is not None:
        argv += ['-p', f'plant:duration:={float(duration)!r}']
    if name == 'bag_recorder':
        argv += ['-p', f'bag_recorder:bag_path:={bag}']
    return argv


@dataclasses.dataclass
class Run:
    """What a by-hand run did: each node's exit code (None: still running when killed),
    its wall time from start to exit, the plant's start-to-exit wall time, and the logs."""
    returncodes: dict[str, int | None]
    wall: dict[str, float | None]
    logs: dict[str, Path]
    timed_out: list[str]
    shm_mapped: list[str]

    def log_tail(self, lines: int = 15) -> str:
        """The last lines of every node's log, for an assertion message."""
        out = []
        for name, path in self.logs.items():
            try:
                text = path.read_text(errors='replace').splitlines()[-lines:]
            except OSError:
                text = ['(no log)']
            out.append(f'--- {name} (exit {self.returncodes.get(name)}) ---\n' + '\n'.join(text))
        return '\n'.join(out)


def _maps_shm(pid: int) -> bool:
    """Whether process ``pid`` has a Fast DDS shared-memory segment mapped."""
    try:
        with open(f'/proc/{pid}/maps') as f:
            return any('/dev/shm/fast' in line for line in f)
    except OSError:
        return False


def run_by_hand(scenario: str, duration: float, *, bag: Path, workdir: Path, domain_id: int,
                env: Mapping[str, str] | None = None,
                prefixes: Mapping[str, Sequence[str]] | None = None,
                bin_dirs: Mapping[str, Path] | None = None,
                timeout: float = 60.0, stagger: float = 0.2) -> Run:
    """Start the nodes of ``scenario`` in :data:`START_ORDER`, each as its own process (env
    ``ros_environment(domain_id)`` unless ``env``, cwd ``workdir``, stdin from /dev/null,
    stdout and stderr to ``workdir/<node>.log``), ``prefixes[node]`` before its argv (``ip
    netns exec NS``, say), the console script of ``bin_dirs[node]`` where given (a venv of
    another ROS 2 distribution, say); wait until every one has exited by itself, at most ``timeout`` s
    of wall time in all, then kill those still running (and all of them on any error)."""
    from robot_2r.domain import ros_environment
    env = dict(ros_environment(domain_id) if env is None else env)
    prefixes = prefixes or {}
    workdir.mkdir(parents=True, exist_ok=True)
    procs: dict[str, subprocess.Popen] = {}
    started: dict[str, float] = {}
    ended: dict[str, float] = {}
    logs: dict[str, Path] = {}
    shm: set[str] = set()
    try:
        for name in (n for n in START_ORDER if n in SCENARIO_NODES[scenario]):
            logs[name] = workdir / f'{name}.log'
            with open(logs[name], 'wb') as log:
                argv = [*prefixes.get(name, ()), *node_command(name, scenario, duration=duration, bag=bag,
                                                               bin_dir=(bin_dirs or {}).get(name))]
                started[name] = time.monotonic()
                procs[name] = subprocess.Popen(argv, env=env, cwd=workdir, stdin=subprocess.DEVNULL,
                                               stdout=log, stderr=subprocess.STDOUT)
            time.sleep(stagger)  # as from one shell after another
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and len(ended) < len(procs):
            for name, proc in procs.items():
                if name in ended:
                    continue
                if proc.poll() is not None:
                    ended[name] = time.monotonic()
                elif _maps_shm(proc.pid):
                    shm.add(name)
            time.sleep(0.02)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
        for proc in procs.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
    timed_out = [n for n in procs if n not in ended]
    return Run(returncodes={n: (None if n in timed_out else p.returncode) for n, p in procs.items()},
               wall={n: (ended[n] - started[n] if n in ended else None) for n in procs},
               logs=logs, timed_out=timed_out, shm_mapped=sorted(shm))


def bag_differences(by_hand: Path, reference: Path, *, limit: int = 20) -> tuple[list[str], list[str]]:
    """Compare two bags, topic by topic, message by message (bag timestamp and every field);
    return (differences, the topics compared: those holding messages in either bag). A topic
    the by-hand recorder subscribed to that nobody published is empty there: it is not
    compared unless the reference holds messages on it. The display's topics are not compared
    (no arm_display is started by hand; a by-hand recorder also keeps the latched ellipse)."""
    from robot_2r.testing import message_fields, read_bag_messages
    a, b = read_bag_messages(by_hand), read_bag_messages(reference)
    diffs: list[str] = []
    from robot_2r.topics import ARM_MARKERS, TARGET_MARKERS
    topics = sorted((set(a) | set(b)) - {ARM_MARKERS, TARGET_MARKERS})
    for topic in topics:
        ma, mb = a.get(topic, []), b.get(topic, [])
        if len(ma) != len(mb):
            diffs.append(f'{topic}: {len(ma)} messages by hand, {len(mb)} in process')
        for i, ((ta, xa), (tb, xb)) in enumerate(zip(ma, mb)):
            fa, fb = message_fields(xa), message_fields(xb)
            if ta != tb or fa != fb:
                diffs.append(f'{topic} message {i}: by hand ({ta}) {fa!r} != in process ({tb}) {fb!r}')
                break
        if len(diffs) >= limit:
            break
    return diffs, topics


# --- two hosts: network namespaces --------------------------------------------------------
def two_hosts_skip_reason() -> str | None:
    """Why network namespaces cannot be made here (None: they can be tried)."""
    if os.geteuid() != 0:
        return 'needs root to create network namespaces (ip netns add)'
    if shutil.which('ip') is None:
        return "the 'ip' command (iproute2) is missing"
    return None


def two_hosts_environment(domain_id: int) -> dict[str, str]:
    """The environment of the nodes on the two hosts: the run's, with DDS over UDPv4 only
    (no shared memory, which would cross the namespaces) and discovery over the subnet."""
    from robot_2r.domain import ros_environment
    env = ros_environment(domain_id)
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    env.pop('ROS_STATIC_PEERS', None)
    return env


class TwoHosts:
    """Two network namespaces ``<tag>a`` and ``<tag>b`` joined by a veth pair, 192.0.2.1/24
    and 192.0.2.2/24, links and loopback up, multicast routed over the veth. A context
    manager: the namespaces are deleted on exit (deleting one deletes its veth end too).
    Raises :class:`OSError` with the command's output if a step fails (after cleaning up)."""

    ADDRESSES = ('192.0.2.1/24', '192.0.2.2/24')

    def __init__(self, tag: str | None = None):
        tag = tag or f'r2r{os.getpid()}'
        self.names = (f'{tag}a', f'{tag}b')
        self.veths = (f'{tag}va'[:15], f'{tag}vb'[:15])
        self._made: list[str] = []

    @staticmethod
    def _ip(*args: str) -> None:
        done = subprocess.run(['ip', *args], stdin=subprocess.DEVNULL, capture_output=True, text=True)
        if done.returncode != 0:
            raise OSError(f'ip {" ".join(args)}: {(done.stderr or done.stdout).strip()} '
                          f'(exit {done.returncode})')

    def prefix(self, host: int) -> list[str]:
        """The argv prefix to run a command on host 0 (A) or 1 (B)."""
        return ['ip', 'netns', 'exec', self.names[host]]

    def __enter__(self) -> TwoHosts:
        try:
            for name in self.names:
                self._ip('netns', 'add', name)
                self._made.append(name)
            a, b = self.names
            va, vb = self.veths
            self._ip('-n', a, 'link', 'add', va, 'type', 'veth', 'peer', 'name', vb, 'netns', b)
            for ns, veth, address in zip(self.names, self.veths, self.ADDRESSES):
                self._ip('-n', ns, 'link', 'set', 'lo', 'up')
                self._ip('-n', ns, 'addr', 'add', address, 'dev', veth)
                self._ip('-n', ns, 'link', 'set', veth, 'multicast', 'on')
                self._ip('-n', ns, 'link', 'set', veth, 'up')
                self._ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', veth)
        except BaseException:
            self.delete()
            raise
        return self

    def delete(self) -> None:
        """Delete the namespaces made (safe to call twice)."""
        while self._made:
            name = self._made.pop()
            subprocess.run(['ip', 'netns', 'del', name], stdin=subprocess.DEVNULL, capture_output=True)

    def __exit__(self, *exc) -> None:
        self.delete()


def run_two_hosts(scenario: str, duration: float, *, bag: Path, workdir: Path, domain_id: int,
                  hosts: TwoHosts, timeout: float = 60.0) -> Run:
    """:func:`run_by_hand` with the plant and the recorder on host A, the trajectory
    generator, the controller (and the contact emulator) on host B."""
    on_a = {'plant', 'bag_recorder'}
    prefixes = {n: hosts.prefix(0 if n in on_a else 1) for n in START_ORDER}
    return run_by_hand(scenario, duration, bag=bag, workdir=workdir, domain_id=domain_id,
                       env=two_hosts_environment(domain_id), prefixes=prefixes, timeout=timeout)
