"""The browser view's cost to a run (robot_2r.view): in-process lockstep contact_wall runs,
interleaved in one process, without the view, with ``view=`` and no browser, and with one
headless Chromium connected (Playwright, when Chromium is installed), all as fast as they
go (pace 0), and with a WebSocket client that takes the page's frames and renders nothing
(the view's own cost of serving a browser, apart from the browser's rendering). Printed: each kind's median wall time of the stepping (the plant's, from the
first step, less the time a pause held it) and its ratio to the run without the view. Goal:
no browser <= 1.03, one browser <= 1.10. The machine is shared: compare the ratios of one
run, not figures across runs.

    .venv/bin/python benchmarks/bench_view.py [--duration 5] [--rounds 3] [--pin]

``--pin`` (2 cores or more): the run on CPU 0, the browser (or socket client) and its
processes on CPU 1, so that Chromium's software rendering does not take the run's core:
what the view costs the run apart from the browser sharing its machine.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / 'results' / 'bench_view.json'
CHROMIUM = '/usr/bin/chromium'
ARGS = ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
        '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run']


def _port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


PIN: dict[str, set[int]] = {}   # --pin: {'run': {0}, 'client': {1}}


def _pin_client() -> None:
    """--pin: this thread (and the processes it starts) on the client's CPU."""
    if PIN:
        os.sched_setaffinity(0, PIN['client'])


def _browse(port: int, ready: threading.Event, stop: threading.Event) -> None:
    """A Chromium tab on the page until ``stop``; resumes the run (started paused) once the
    page shows it, so that the browser is connected from the first step."""
    from playwright.sync_api import sync_playwright
    _pin_client()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={'width': 1280, 'height': 800})
        deadline = time.monotonic() + 60
        while True:
            try:
                page.goto(f'http://127.0.0.1:{port}/')
                break
            except Exception:  # noqa: BLE001 - not served yet
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        while 'paused' not in page.inner_text('body'):
            time.sleep(0.05)
        page.get_by_role('button', name='Resume').click(force=True)
        ready.set()
        while not stop.wait(0.1):
            pass
        browser.close()


def _listen(port: int, ready: threading.Event, stop: threading.Event) -> None:
    """A WebSocket client of the page that takes every frame and renders nothing: what the
    view itself costs to serve one browser, without the browser's rendering."""
    import asyncio

    import viser
    import websockets
    _pin_client()

    async def main() -> None:
        deadline = time.monotonic() + 60
        while True:
            try:   # viser closes a connection that does not name its version
                ws = await websockets.connect(f'ws://127.0.0.1:{port}', max_size=None,
                                              subprotocols=[f'viser-v{viser.__version__}'])
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.1)
        async with ws:
            ready.set()
            while not stop.is_set():
                try:
                    await asyncio.wait_for(ws.recv(), timeout=0.2)
                except TimeoutError:
                    continue
                except websockets.ConnectionClosed:
                    return
    asyncio.run(main())


def _one(kind: str, duration: float) -> float:
    import robot_2r
    from robot_2r.view import ViewSettings
    view = False
    stop, ready = threading.Event(), threading.Event()
    browser = None
    if kind != 'without':
        port = _port()
        view = ViewSettings(port=port, pace=0.0, linger=False, paused=kind == 'browser')
        if kind in ('browser', 'socket'):
            browser = threading.Thread(target=_browse if kind == 'browser' else _listen, args=(port, ready, stop),
                                       daemon=True)
            browser.start()
    scratch = tempfile.mkdtemp(prefix='robot_2r-bench-view-')   # two runs may start in one second
    try:
        result = robot_2r.simulate('contact_wall', duration=duration, bag=Path(scratch) / 'bag', view=view)
    finally:
        stop.set()
        if browser is not None:
            browser.join(timeout=30)
        shutil.rmtree(scratch, ignore_errors=True)
    assert result.ok, result.failure
    return result.wall_time - result.plant.get('paused_wall_time', 0.0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=5.0)
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--pin', action='store_true', help='the run on CPU 0, the browser on CPU 1')
    args = parser.parse_args(argv)
    if args.pin:
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) < 2:
            parser.error('--pin: needs 2 CPUs or more')
        PIN.update(run={cpus[0]}, client={cpus[1]})
        os.sched_setaffinity(0, PIN['run'])   # before any thread: the run's threads inherit it
    kinds = ['without', 'view', 'socket']
    try:
        import playwright.sync_api  # noqa: F401
        if Path(CHROMIUM).exists():
            kinds.append('browser')
    except ImportError:
        pass
    _one('without', 1.0)   # warm-up: imports, the first participant
    times: dict[str, list[float]] = {k: [] for k in kinds}
    for _ in range(args.rounds):
        for kind in kinds:
            times[kind].append(_one(kind, args.duration))
    base = statistics.median(times['without'])
    out = {'duration_s': args.duration, 'rounds': args.rounds, 'pinned': bool(PIN),
           'median_wall_s': {k: statistics.median(v) for k, v in times.items()},
           'ratio': {k: statistics.median(v) / base for k, v in times.items()}, 'runs_s': times}
    print(f'bench_view: contact_wall {args.duration:g} s lockstep in-process, as fast as it goes, '
          f'{args.rounds} interleaved rounds' + (', the run on CPU 0, the browser on CPU 1' if PIN else ''))
    for kind in kinds:
        label = {'without': 'without the view', 'view': 'view, no browser', 'socket': 'view, one socket',
                 'browser': 'view, one browser'}[kind]
        print(f'  {label:20s} median {out["median_wall_s"][kind]:6.3f} s   ratio {out["ratio"][kind]:5.3f}'
              f'   runs {", ".join(f"{t:.3f}" for t in times[kind])}')
    if 'browser' not in kinds:
        print('  (no Chromium or Playwright here: the browser case was left out)')
    RESULTS.parent.mkdir(exist_ok=True)
    (RESULTS.with_name('bench_view_pinned.json') if PIN else RESULTS).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    code = main()
    sys.stdout.flush()
    # Seen once on this VM: a segmentation fault in interpreter teardown after the runs
    # (no Python frame; Playwright's and rclpy's threads were gone). The figures are
    # printed and written by then; end without the teardown rather than fail `make bench`.
    os._exit(code)
