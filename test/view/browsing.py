"""Helpers of the view's browser tests (conftest.py puts this folder on sys.path)."""
from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

BIN = Path(sys.executable).parent
STATUS = re.compile(r't = ([0-9.]+) s · step (\d+)')


def free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class SimProcess:
    """robot-2r-sim (or another of the suite's commands, ``program``) as a process of its
    own (stderr to a file, ``env`` its environment), stopped with SIGINT."""

    def __init__(self, tmp_path: Path, *args: str, env: dict | None = None, program: str = 'robot-2r-sim'):
        self.err = tmp_path / f'{program}-{time.monotonic_ns()}.err'
        self.proc = subprocess.Popen([str(BIN / program), *args], stdout=subprocess.PIPE,
                                     stderr=self.err.open('w'), text=True, env=env)

    def stderr(self) -> str:
        return self.err.read_text()

    def wait_for(self, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.stderr():
            assert self.proc.poll() is None, f'robot-2r-sim ended: {self.stderr()}'
            assert time.monotonic() < deadline, f'no {text!r} within {timeout} s: {self.stderr()}'
            time.sleep(0.05)

    def stop(self, timeout: float = 30.0) -> tuple[int, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        out, _ = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out


class SceneReader:
    """What a page received over its WebSocket, decoded message by message: the latest
    props of each scene node by name (``position``, ``points``...)."""

    def __init__(self, page):
        self.nodes: dict[str, dict] = {}
        self.messages = 0
        page.on('websocket', lambda ws: ws.on('framereceived', self._frame))

    def _frame(self, payload) -> None:
        import msgspec
        import numpy as np
        import zstandard
        if isinstance(payload, str):
            return
        data = bytes(payload)
        inner_len = int.from_bytes(data[:8], 'little')
        comp_len = int.from_bytes(data[8:16], 'little')
        inner = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(data[16:16 + comp_len],
                                                                              max_output_size=inner_len))
        offset, buffers = 16 + comp_len, []
        for n in inner.get('binaryBufferLengths', ()):
            offset += (8 - offset % 8) % 8
            buffers.append(data[offset:offset + n])
            offset += n

        def resolve(value):
            if isinstance(value, dict) and '__binary_index' in value:
                return np.frombuffer(buffers[value['__binary_index']], dtype=np.dtype(value['dtype']))
            if isinstance(value, dict):
                return {k: resolve(v) for k, v in value.items()}
            return value
        for message in inner['messages']:
            self.messages += 1
            name = message.get('name')
            if not isinstance(name, str):
                continue
            node = self.nodes.setdefault(name, {})
            if isinstance(message.get('props'), dict):
                node.update(resolve(message['props']))
            if isinstance(message.get('updates'), dict):
                node.update(resolve(message['updates']))
            for key in ('position', 'wxyz'):
                if key in message:
                    node[key] = message[key]


def status(page) -> tuple[float, int, str]:
    """The page's status line: (simulation time s, step, the page's whole text)."""
    text = page.inner_text('body')
    m = STATUS.search(text)
    assert m, text[:400]
    return float(m.group(1)), int(m.group(2)), text


def wait_status(page, predicate, timeout: float):
    """Poll the page's status until ``predicate(t, k, text)``; AssertionError after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        t, k, text = status(page) if STATUS.search(page.inner_text('body')) else (-1.0, -1, '')
        if t >= 0 and predicate(t, k, text):
            return t, k, text
        if time.monotonic() > deadline:
            body = page.inner_text('body')
            m = STATUS.search(body)
            raise AssertionError(f'page status never matched: {body[m.start():m.start() + 120] if m else body[:400]}')
        time.sleep(0.05)


def choose_pace(page, current: str, pace: str) -> None:
    """Pick ``pace`` in the page's Pace dropdown (which shows ``current``), as a user does:
    open it, click the option."""
    page.locator(f'input[role="combobox"][value="{current}"]').click()
    page.get_by_role('option', name=pace, exact=True).click()


def enter(field, text: str) -> None:
    """Type ``text`` into a page's input field, as a user does, and press Enter."""
    field.fill(text)
    field.press('Enter')


def wait_for_word(page, word: str, deadline: float) -> None:
    """Poll the page until its text holds ``word``; AssertionError (with the page's text)
    once ``time.monotonic()`` passes ``deadline``."""
    while word not in page.inner_text('body'):
        assert time.monotonic() < deadline, page.inner_text('body')[:600]
        time.sleep(0.05)


def input_values(page) -> list[str]:
    """What every input of the page holds now (the DOM's values, not the attributes)."""
    return page.eval_on_selector_all('input', 'els => els.map(e => e.value)')


def bag_messages(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of a bag, a topic: [(bag time ns, raw CDR bytes)]."""
    from rosbags.rosbag2 import Reader
    out: dict[str, list] = {}
    with Reader(bag) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, bytes(raw)))
    return out


def assert_same_messages(a_bag: Path, b_bag: Path) -> dict[str, list]:
    """The two bags hold the same topics and messages, byte for byte at the same bag time;
    returns the first's messages."""
    a, b = bag_messages(a_bag), bag_messages(b_bag)
    assert sorted(a) == sorted(b)
    for topic in a:
        assert len(a[topic]) == len(b[topic]), topic
        first = next((i for i, (x, y) in enumerate(zip(a[topic], b[topic])) if x != y), None)
        assert first is None, f'{topic}: message {first} differs'
    return a
