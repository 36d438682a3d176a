"""Checks that a file is a picture people can look at: signature, size, not blank."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def assert_png(path: Path, min_size=(600, 400), max_size=(2400, 1800)) -> tuple[int, int]:
    path = Path(path)
    assert path.is_file(), path
    assert path.read_bytes()[:8] == PNG_SIGNATURE, f'{path}: not a PNG'
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        w, h = im.size
        pixels = np.asarray(im.convert('L'), dtype=float)
    assert min_size[0] <= w <= max_size[0] and min_size[1] <= h <= max_size[1], (path, w, h)
    # Not blank: a real plot has lines and text, so plenty of non-white pixels and contrast.
    assert pixels.std() > 10.0, f'{path}: looks blank'
    assert (pixels < 128).mean() > 0.005, f'{path}: hardly anything drawn'
    return w, h


def assert_gif(path: Path, frames: int | None = None) -> tuple[int, int, int]:
    path = Path(path)
    assert path.read_bytes()[:6] in (b'GIF89a', b'GIF87a'), f'{path}: not a GIF'
    with Image.open(path) as im:
        n = im.n_frames
        w, h = im.size
        first = np.asarray(im.convert('L'), dtype=float)
        im.seek(n - 1)
        last = np.asarray(im.convert('L'), dtype=float)
    assert 200 <= w <= 1200 and 200 <= h <= 1200, (w, h)
    assert first.std() > 10.0
    assert np.abs(first - last).mean() > 0.1, 'the arm does not move'
    if frames is not None:
        assert n == frames, (n, frames)
    return w, h, n


def assert_report_pictures(out: Path, free: str, contact: str, *, gif_frames: int) -> None:
    """What robot-2r-analyze --gif draws for a free run and a contact run into ``out``:
    Fig. 3.3c, each run's tracking error, torques and animation, and a contact plot for
    the contact run only."""
    out = Path(out)
    assert_png(out / 'fig3_3c.png')
    for name in (free, contact):
        assert_png(out / f'{name}_tracking_error.png')
        assert_png(out / f'{name}_torques.png')
        assert_gif(out / f'{name}_arm.gif', frames=gif_frames)
    assert_png(out / f'{contact}_contact.png')
    assert not (out / f'{free}_contact.png').exists()
