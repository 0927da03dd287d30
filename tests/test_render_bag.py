"""scripts/render_bag.py: a video and the gait tiles of a bag, rendered offscreen (EGL).

The bag is bags/sample_unplanned_10cm.mcap (committed), 1 s around the downstep at 320x180:
the MP4 read back has one frame per 1/30 s of sim time, the robot walks across the frames (the
camera follows the pelvis, so the red downstep section slides backwards in the picture, and
consecutive frames differ), and the tiles are written. Without an OpenGL context the script
says so and exits 3. About 10-20 s on the 2-core machine.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'scripts' / 'render_bag.py'
BAG = ROOT / 'bags' / 'sample_unplanned_10cm.mcap'
START_S, END_S, FPS = 6.2, 7.2, 30  # the section is placed at 5.27 s and met at about 7.0 s
WIDTH, HEIGHT, N_TILES = 320, 180, 6


def _run(*args: str, env: dict | None = None, timeout: float = 300.0):
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=ROOT,
    )


def _red_mask(frame: np.ndarray) -> np.ndarray:
    """Pixels of the section box (rgba 0.75 0.2 0.2, lit)."""
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    return (r > 120) & (r > 2 * g) & (r > 2 * b)


def _pairs(items):
    return zip(items[:-1], items[1:], strict=True)


@pytest.fixture(scope='module')
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp('render')
    video, tiles = out / 'run.mp4', out / 'tiles.png'
    res = _run(
        str(BAG),
        *('--out', str(video), '--tiles', str(tiles), '--start', str(START_S)),
        *('--end', str(END_S), '--fps', str(FPS), '--size', f'{WIDTH}x{HEIGHT}'),
        *('--n-tiles', str(N_TILES)),
    )
    assert res.returncode == 0, res.stdout + res.stderr
    return video, tiles, res


def test_the_video_has_a_frame_per_tick_of_the_frame_rate(rendered):
    import av

    video, _, res = rendered
    with av.open(str(video)) as container:
        stream = container.streams.video[0]
        assert (stream.codec_context.name, stream.width, stream.height) == ('h264', WIDTH, HEIGHT)
        frames = [f.to_ndarray(format='rgb24') for f in container.decode(stream)]
    assert len(frames) == round((END_S - START_S) * FPS) + 1 == 31
    assert 'rendered 31/31 frames (100 %)' in res.stderr  # progress
    assert f'wrote {video} (31 frames' in res.stdout


def test_the_robot_walks_across_the_frames(rendered):
    import av

    with av.open(str(rendered[0])) as container:
        frames = [f.to_ndarray(format='rgb24') for f in container.decode(video=0)]
    # the section slides backwards (to the left) as the pelvis the camera follows walks forward
    xs = []
    for f in frames:
        mask = _red_mask(f)
        assert mask.sum() > 50, 'the section is not in the picture'
        xs.append(np.nonzero(mask)[1].mean())
    shift = xs[0] - xs[-1]
    assert shift > 30, f'the section moved {shift:.0f} px left over 1 s of walking'
    # and every frame differs from the one before (legs swinging, ground passing)
    diffs = [np.abs(b.astype(int) - a.astype(int)).mean() for a, b in _pairs(frames)]
    assert min(diffs) > 0.2, diffs


def test_the_tiles_are_written(rendered):
    import matplotlib.image

    _, tiles, res = rendered
    image = matplotlib.image.imread(tiles)
    tile_width = WIDTH - 2 * (WIDTH // 4)
    assert image.shape[:2] == (HEIGHT, N_TILES * tile_width)
    assert f'wrote {tiles} ({N_TILES} tiles' in res.stdout
    strips = [image[:, k * tile_width : (k + 1) * tile_width] for k in range(N_TILES)]
    assert all(np.abs(a - b).mean() > 0.005 for a, b in _pairs(strips))


def test_no_gl_context_is_said_and_exits_3(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ('DISPLAY', 'WAYLAND_DISPLAY')}
    env['MUJOCO_GL'] = 'glfw'  # a display-bound context, and no display
    res = _run(str(BAG), '--out', str(tmp_path / 'x.mp4'), '--no-tiles', env=env)
    assert res.returncode == 3, res.stdout + res.stderr
    assert 'cannot render: no OpenGL context' in res.stderr
    assert not (tmp_path / 'x.mp4').exists()


def test_bad_input_is_refused(tmp_path):
    res = _run(str(tmp_path / 'missing.mcap'))
    assert res.returncode == 2 and 'no such bag' in res.stderr
    res = _run(str(BAG), '--start', '50', '--end', '60', '--no-tiles')
    assert res.returncode == 2 and 'outside the bag' in res.stderr
    res = _run(str(BAG), '--size', '321x180')
    assert res.returncode == 2 and 'even' in res.stderr
    assert _run('--help').returncode == 0
