"""Fixtures of the view's browser tests: headless Chromium (Debian's ``chromium``) driven by
Playwright, a free port, a robot-2r-sim --view run as a real process, and a reader of what
the page received over its WebSocket (viser's wire format: zstd-compressed msgpack, then
raw binary buffers), so a test reads back the scene the page holds.

Where Chromium or Playwright is missing these tests skip with a one-line reason, unless
ROBOT_2R_BROWSER=1 (CI, .ci/run), where that is a failure. Screenshots are kept under
$ROBOT_2R_ARTEFACTS (default: the test's tmp_path) as artefacts of the run.
"""
from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from browsing import SceneReader, SimProcess  # noqa: E402

CHROMIUM = '/usr/bin/chromium'
ARGS = ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
        '--disable-background-networking', '--disable-component-update', '--disable-sync', '--no-first-run']


def _missing() -> str | None:
    if not Path(CHROMIUM).exists() and not shutil.which('chromium'):
        return 'no Chromium (apt-get install -y chromium)'
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return 'no Playwright (pip install playwright)'
    return None


@pytest.fixture(scope='session')
def browser():
    """A headless Chromium (Playwright's Browser), for the session."""
    reason = _missing()
    if reason:
        if os.environ.get('ROBOT_2R_BROWSER') == '1':
            pytest.fail(f'ROBOT_2R_BROWSER=1 but {reason}')
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


@pytest.fixture
def artefacts(tmp_path) -> Path:
    root = os.environ.get('ROBOT_2R_ARTEFACTS')
    path = Path(root) if root else tmp_path / 'artefacts'
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture
def sim(tmp_path):
    """Start robot-2r-sim (or ``program``) with arguments; every one started is stopped at the end."""
    started: list[SimProcess] = []

    def start(*args: str, env: dict | None = None, program: str = 'robot-2r-sim') -> SimProcess:
        p = SimProcess(tmp_path, *args, env=env, program=program)
        started.append(p)
        return p
    yield start
    for p in started:
        if p.proc.poll() is None:
            p.proc.kill()
            p.proc.wait()


@pytest.fixture
def open_page(browser):
    """Open a URL in a new tab (page, its SceneReader); closed after the test."""
    pages = []

    def open_(url: str):
        page = browser.new_page(viewport={'width': 1280, 'height': 1000})
        pages.append(page)
        scene = SceneReader(page)
        page.goto(url)
        return page, scene
    yield open_
    for page in pages:
        if not page.is_closed():
            page.close()
