"""The live page shared, stalled and left, in a real browser (headless Chromium driven by
Playwright): two tabs on one run see and steer it alike; served beyond 127.0.0.1 the page
is view-only unless --view-control, even to a client that ignores ``disabled``; a tab
closed, reopened or stalled mid-run changes nothing in the bag."""
from __future__ import annotations

import json
import subprocess
import time

import msgspec
import pytest
from browsing import (
    BIN,
    assert_same_messages,
    choose_pace,
    enter,
    free_port,
    input_values,
    status,
    wait_for_word,
    wait_status,
)

from robot_2r import topics
from robot_2r.analysis.bag import load_run

STIFF_0 = '[600.0, 0.0, 0.0, 600.0]'
STIFF_1 = '[250.0, 0.0, 0.0, 250.0]'


def _stiffness_field(page):
    return page.locator(f'input[value="{STIFF_0}"]').element_handle(timeout=60_000)


def test_two_tabs_see_and_steer_the_same_run(open_page, sim, tmp_path):
    """Tabs A and B on one run: a step taken from B shows in both, both show the run
    advancing, a pause from B holds A at the same step, a stiffness set in B shows in A's
    control, and the bag records that change once."""
    port = free_port()
    bag_path = tmp_path / 'bag'
    run = sim('--scenario', 'free', '--duration', '4', '--bag', str(bag_path), '--view', '--view-port', str(port),
              '--view-paused')
    run.wait_for('view on', 60)
    a, _ = open_page(f'http://127.0.0.1:{port}/')
    b, _ = open_page(f'http://127.0.0.1:{port}/')
    for page in (a, b):
        wait_status(page, lambda t, k, text: 'paused' in text, 60)
    b.get_by_role('button', name='Step').click()
    for page in (a, b):
        wait_status(page, lambda t, k, text: k == 1, 30)
    # at 0.1x the 4 s run lasts 40 s: a Pause that a slow browser delivers late still lands
    # before the end; the pace chosen in A shows in B
    choose_pace(a, '1x', '0.1x')
    b.locator('input[role="combobox"][value="0.1x"]').wait_for(timeout=60_000)
    a.get_by_role('button', name='Resume').click()
    for page in (a, b):   # the button's label follows the run in both tabs
        page.get_by_role('button', name='Pause', exact=True).wait_for(timeout=60_000)
    seen = {id(a): [], id(b): []}
    deadline = time.monotonic() + 60
    while min(len(set(v)) for v in seen.values()) < 3:   # both tabs see three steps or more go by
        assert time.monotonic() < deadline, seen
        for page in (a, b):
            seen[id(page)].append(status(page)[1])
        time.sleep(0.1)
    assert all(v == sorted(v) for v in seen.values()), seen
    b.get_by_role('button', name='Pause').click()
    ka = wait_status(a, lambda t, k, text: 'paused' in text, 60)[1]
    time.sleep(0.5)   # the frame of the step the pause holds has reached both
    assert status(a)[1] == status(b)[1] == max(ka, status(a)[1]), (status(a)[:2], status(b)[:2])
    assert a.get_by_role('button', name='Resume').count() == 1   # A's button follows B's pause
    assert STIFF_0 in input_values(a)
    field = _stiffness_field(b)
    enter(field, STIFF_1)
    deadline = time.monotonic() + 30
    while 'accepted' not in a.inner_text('body') or STIFF_1 not in input_values(a):
        assert time.monotonic() < deadline, (a.inner_text('body')[:600], input_values(a))
        time.sleep(0.05)
    assert STIFF_0 not in input_values(a)
    choose_pace(a, '0.1x', 'max')
    a.get_by_role('button', name='Resume').click()
    for page in (a, b):
        wait_status(page, lambda t, k, text: 'finished' in text, 60)
    assert run.stop()[0] == 0, run.stderr()
    changes = [c for c in load_run(bag_path).parameter_changes if c['name'] == 'stiffness']
    assert len(changes) == 1 and changes[0]['new'] == json.loads(STIFF_1), changes


def _decode(data: bytes) -> list[dict]:
    """The messages of one server frame (viser's wire format, as browsing.SceneReader)."""
    import zstandard
    inner_len = int.from_bytes(data[:8], 'little')
    comp_len = int.from_bytes(data[8:16], 'little')
    inner = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(data[16:16 + comp_len],
                                                                          max_output_size=inner_len))
    return inner['messages']


def _gui_uuids(host: str, port: int, seconds: float = 3.0) -> tuple[object, dict[str, str]]:
    """A raw WebSocket client of the page (it ignores ``disabled``, as a hand-made one
    would) and the GUI controls it was sent, label -> uuid."""
    import viser
    from websockets.sync.client import connect
    ws = connect(f'ws://{host}:{port}', max_size=None, open_timeout=30, subprotocols=[f'viser-v{viser.__version__}'])
    uuids: dict[str, str] = {}
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            data = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        if isinstance(data, str):
            continue
        for message in _decode(data):
            props = message.get('props')
            if isinstance(props, dict) and 'label' in props and 'uuid' in message:
                uuids.setdefault(props['label'], message['uuid'])
    return ws, uuids


def _send_update(ws, uuid: str, updates: dict) -> None:
    ws.send(msgspec.msgpack.encode({'type': 'GuiUpdateMessage', 'uuid': uuid, 'updates': updates}))


@pytest.mark.parametrize('control', [False, True], ids=['view-only', 'view-control'])
def test_served_beyond_127_0_0_1_the_page_is_view_only_unless_view_control(open_page, sim, tmp_path, control):
    """--view-host 127.0.0.2 (loopback, not 127.0.0.1): the page has no controls (the
    parameters as text, no Pause, Step or input), not even for a client that ignores what
    the page shows: the server sent it none to address; --view-paused is refused (one line,
    exit 2); the bag has no parameter change. With --view-control the same page steers
    the run: Resume, a stiffness accepted and recorded."""
    port = free_port()
    bag_path = tmp_path / 'bag'
    if not control:   # started paused it could never resume: refused before any node
        done = subprocess.run([str(BIN / 'robot-2r-sim'), '--duration', '1', '--bag', str(bag_path), '--view',
                               '--view-host', '127.0.0.2', '--view-port', str(port), '--view-paused'],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2 and done.stderr.count('\n') == 1 and '--view-paused' in done.stderr, done.stderr
    args = ['--scenario', 'free', '--duration', '4', '--bag', str(bag_path), '--view', '--view-host', '127.0.0.2',
            '--view-port', str(port)] + (['--view-control', '--view-paused'] if control else [])
    run = sim(*args)
    run.wait_for(f'view on http://127.0.0.2:{port}/', 60)
    page, _ = open_page(f'http://127.0.0.2:{port}/')
    wait_status(page, lambda t, k, text: True, 60)
    if control:
        field = _stiffness_field(page)
        pause = page.get_by_role('button', name='Resume')
        assert field.is_enabled() and pause.is_enabled() and 'view only' not in page.inner_text('body')
        # set while paused (applied from the next step), so a slow browser's late fill
        # cannot land after the 4 s run's end
        enter(field, STIFF_1)
        wait_for_word(page, 'accepted', time.monotonic() + 30)
        pause.click()   # started paused: Resume
    else:
        text = page.inner_text('body')
        assert 'view only' in text and f'stiffness = {STIFF_0}' in text, text[:1500]
        for name in ('Pause', 'Resume', 'Step'):
            assert page.get_by_role('button', name=name, exact=True).count() == 0, name
        assert STIFF_0 not in input_values(page)   # shown as text, no input holds it
        ws, uuids = _gui_uuids('127.0.0.2', port)
        assert not {'stiffness', 'damping', 'Pause', 'Step', 'Pace'} & set(uuids), sorted(uuids)
        ws.close()
    wait_status(page, lambda t, k, text: 'finished' in text, 90)
    assert run.stop()[0] == 0, run.stderr()
    result = load_run(bag_path)
    changes = [c for c in result.parameter_changes if c['name'] == 'stiffness']
    assert len(changes) == (1 if control else 0), changes


def test_a_tab_closed_reopened_or_stalled_changes_nothing_in_the_bag(open_page, sim, tmp_path):
    """A paced lockstep run with --view: its tab closed mid-run, a new one opened (a
    reconnect), and that one's JavaScript stalled for 2 s of wall time in a busy loop; the
    bag equals a run's without the view, message for message, byte for byte."""
    port = free_port()
    viewed = tmp_path / 'viewed'
    run = sim('--scenario', 'contact_wall', '--duration', '20', '--bag', str(viewed), '--view', '--view-port',
              str(port), '--view-paused')
    run.wait_for('view on', 60)
    first, _ = open_page(f'http://127.0.0.1:{port}/')
    wait_status(first, lambda t, k, text: 'paused' in text, 60)
    # at 0.5x the 20 s run lasts 40 s: the reconnect comes mid-run however slow the
    # browser (at 1x a loaded machine's took past 17 s); max once it is done
    choose_pace(first, '1x', '0.5x')
    first.get_by_role('button', name='Resume').click()
    wait_status(first, lambda t, k, text: t > 0.3, 60)
    first.close()
    second, scene = open_page(f'http://127.0.0.1:{port}/')
    t_open = wait_status(second, lambda t, k, text: t > 0.3, 60)[0]
    assert t_open < 17.0, 'the run was over before the tab reconnected'
    before = scene.messages
    second.evaluate('() => { const end = Date.now() + 2000; while (Date.now() < end) {} }')
    t_after = wait_status(second, lambda t, k, text: True, 60)[0]
    assert t_after > t_open and scene.messages > before
    choose_pace(second, '0.5x', 'max')
    wait_status(second, lambda t, k, text: 'finished' in text, 90)
    assert run.stop()[0] == 0, run.stderr()
    reference = tmp_path / 'reference'
    done = subprocess.run([str(BIN / 'robot-2r-sim'), '--scenario', 'contact_wall', '--duration', '20', '--quiet',
                           '--bag', str(reference)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    a = assert_same_messages(viewed, reference)
    assert len(a[topics.JOINT_STATES]) == 20000
