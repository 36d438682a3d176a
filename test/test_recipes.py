"""The recipes of README.md, examples/README.md and docs/standalone.md run as written, in
order, in a fresh clone: every fenced shell block (```sh, ```bash, ```shell) of each file,
one clone a file (its tracked files copied, ``.venv`` linked to the one running this test),
fails the test on a non-zero exit, a traceback or a block still running after
``BLOCK_TIMEOUT`` s.

How a block runs, chosen by an HTML comment on the line before its fence:

* no comment: the block is one ``bash -e`` script in the clone (the shell a user pastes it
  into), with ``.venv/bin`` first on ``PATH`` as after ``. .venv/bin/activate``. A command
  ending in ``&`` runs in the background for the rest of the block; whatever is still
  running when the block ends gets SIGINT (as Ctrl-C), then SIGKILL 10 s later, and its
  exit code is not checked.
* ``<!-- recipe: shells -->``: one shell a line, as the text asks ("one shell per node",
  "in both shells"): each command line starts in its own ``bash -e`` in the order written,
  ``SHELL_STAGGER`` s apart, all running at once; ``export`` lines are run in every shell
  first; every one must end by itself with exit 0.
* ``<!-- recipe: skip: REASON -->``: not run (``make test`` runs this test).

Every block runs with ``ROS_DOMAIN_ID`` set to a domain this test holds (a user's shell on
a domain of its own), and an ``export ROS_DOMAIN_ID=N`` in a block is given that domain
instead of N, so that runs of this test in parallel never meet.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from robot_2r.domain import DomainLock, ros_environment

ROOT = Path(__file__).resolve().parent.parent
DOCUMENTS = ('README.md', 'examples/README.md', 'docs/standalone.md')
SHELLS = ('sh', 'bash', 'shell')
BLOCK_TIMEOUT = 900.0   # s of wall time a block may take (README's runs, on a loaded 2-core VM)
SHELL_STAGGER = 1.0     # s between the shells of a `shells` block, as a user opens one after another
STOP_GRACE = 10.0       # s between SIGINT and SIGKILL for what a block left running

_FENCE = re.compile(r'^```(\w*)\s*$')
_MARKER = re.compile(r'^<!--\s*recipe:\s*(skip|shells)\b:?\s*(.*?)\s*-->\s*$')


@dataclass
class Block:
    document: str
    line: int          # where its fence opens, 1-based
    text: str
    mode: str          # 'script', 'shells' or 'skip'
    reason: str = ''


def shell_blocks(document: str, text: str) -> list[Block]:
    """The fenced shell blocks of a Markdown text, each with how it is to be run."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        fence = _FENCE.match(lines[i])
        if not fence:
            i += 1
            continue
        start, body = i, []
        i += 1
        while i < len(lines) and not lines[i].startswith('```'):
            body.append(lines[i])
            i += 1
        i += 1
        if fence.group(1) not in SHELLS:
            continue
        before = next((lines[j] for j in range(start - 1, -1, -1) if lines[j].strip()), '')
        marker = _MARKER.match(before.strip())
        mode, reason = (marker.group(1), marker.group(2)) if marker else ('script', '')
        blocks.append(Block(document, start + 1, '\n'.join(body) + '\n', mode, reason))
    return blocks


def test_shell_blocks_are_found_with_their_markers():
    text = ('x\n```sh\na\n```\n\n<!-- recipe: shells -->\n```bash\nb\nc\n```\n'
            '<!-- recipe: skip: too long -->\n\n```sh\nd\n```\n```python\ne\n```\n')
    assert [(b.line, b.text, b.mode, b.reason) for b in shell_blocks('t.md', text)] == [
        (2, 'a\n', 'script', ''), (7, 'b\nc\n', 'shells', ''), (13, 'd\n', 'skip', 'too long')]


def test_the_runner_reports_what_fails_and_stops_what_is_left_running(tmp_path):
    logs = tmp_path / 'logs'
    logs.mkdir()
    with DomainLock(use_env=False) as lock:
        script = _run(Block('x.md', 1, 'true\nfalse\necho never\n', 'script'), tmp_path, lock.domain_id, logs)
        shells = _run(Block('x.md', 2, 'export ROS_DOMAIN_ID=42\necho "domain $ROS_DOMAIN_ID"\nexit 3\n', 'shells'),
                      tmp_path, lock.domain_id, logs)
        started = time.monotonic()
        background = _run(Block('x.md', 3, 'sleep 100 &\npython -c "raise ValueError(1)" || true\n', 'script'),
                          tmp_path, lock.domain_id, logs)
        stopped_in = time.monotonic() - started
        domain = lock.domain_id
    assert len(script) == 1 and script[0].startswith('x.md:1: `false` exited 1')
    assert 'never' not in (logs / 'x-1-0.log').read_text()            # bash -e: it stopped there
    assert (logs / 'x-2-0.log').read_text() == f'domain {domain}\n'    # the test's domain, in every shell
    assert len(shells) == 1 and shells[0].startswith('x.md:2: `exit 3` exited 3')
    assert len(background) == 1 and 'printed a traceback' in background[0]
    assert stopped_in < 30.0                                          # the sleep was stopped


def _clone(dest: Path) -> Path:
    """The tracked files of this checkout (as a fresh clone has them), with .venv linked."""
    listed = subprocess.run(['git', 'ls-files', '-z'], cwd=ROOT, capture_output=True, check=True)
    for name in filter(None, listed.stdout.decode().split('\0')):
        source = ROOT / name
        if source.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / name)
    (dest / '.venv').symlink_to(Path(sys.prefix))   # the venv running this test
    return dest


def _env(domain: int, clone: Path) -> dict[str, str]:
    env = ros_environment(domain)
    env['PATH'] = f'{clone / ".venv" / "bin"}:{env.get("PATH", "")}'
    env['VIRTUAL_ENV'] = str(clone / '.venv')
    env.pop('ROBOT_2R_RUN_FILE', None)
    return env


def _stop(proc: subprocess.Popen) -> None:
    """SIGINT to the process group of a shell (what it left running too), then SIGKILL."""
    for sig in (signal.SIGINT, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + STOP_GRACE
        while time.monotonic() < deadline:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)


_FAILED = '[recipe] failed: '


def _start(script: str, clone: Path, env, log: Path) -> subprocess.Popen:
    """``script`` in ``bash -e``, in its own session; the command that failed is logged."""
    trap = f"trap 'echo \"{_FAILED}$BASH_COMMAND\"' ERR\n"
    with open(log, 'wb') as out:
        return subprocess.Popen(['bash', '-e', '-c', trap + script], cwd=clone, env=env, stdin=subprocess.DEVNULL,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)


def _with_domain(text: str, domain: int) -> str:
    return re.sub(r'(export\s+ROS_DOMAIN_ID=)\d+', rf'\g<1>{domain}', text)


def _run(block: Block, clone: Path, domain: int, logs: Path) -> list[str]:
    """Run one block; the problems found (empty when it ran as written)."""
    text = _with_domain(block.text, domain)
    env = _env(domain, clone)
    if block.mode == 'shells':
        lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith('#')]
        exports = '\n'.join(ln for ln in lines if ln.lstrip().startswith('export '))
        scripts = [f'{exports}\n{ln}\n' for ln in lines if not ln.lstrip().startswith('export ')]
    else:
        scripts = [text]
    procs = []
    try:
        for n, script in enumerate(scripts):
            log = logs / f'{Path(block.document).stem}-{block.line}-{n}.log'
            procs.append((script.strip().splitlines()[-1], log, _start(script, clone, env, log)))
            if block.mode == 'shells':
                time.sleep(SHELL_STAGGER)
        deadline = time.monotonic() + BLOCK_TIMEOUT
        while time.monotonic() < deadline and any(p.poll() is None for _, _, p in procs):
            time.sleep(0.2)
    finally:
        for _, _, proc in procs:
            _stop(proc)
            proc.wait()
    problems = []
    for command, log, proc in procs:
        output = log.read_text(errors='replace')
        failed = [ln[len(_FAILED):] for ln in output.splitlines() if ln.startswith(_FAILED)]
        command = failed[0] if failed else command
        tail = '\n'.join(output.splitlines()[-15:])
        if proc.returncode != 0:
            problems.append(f'{block.document}:{block.line}: `{command}` exited {proc.returncode}:\n{tail}')
        elif 'Traceback (most recent call last)' in output:
            problems.append(f'{block.document}:{block.line}: `{command}` printed a traceback:\n{tail}')
    return problems


@pytest.mark.parametrize('document', DOCUMENTS)
def test_every_shell_block_runs_as_written_in_a_fresh_clone(document, tmp_path):
    blocks = shell_blocks(document, (ROOT / document).read_text())
    assert blocks, f'{document} has no shell block'
    clone = _clone(tmp_path / 'clone')
    logs = tmp_path / 'logs'
    logs.mkdir()
    with DomainLock(use_env=False) as lock:
        for block in blocks:
            if block.mode == 'skip':
                assert block.reason, f'{document}:{block.line}: a skipped block says why'
                continue
            problems = _run(block, clone, lock.domain_id, logs)
            assert not problems, '\n\n'.join(problems)
