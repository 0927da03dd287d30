"""Video and gait tiles of a run, rendered offscreen with MuJoCo from the state in its bag.

The robot is the project's model at the recorded qpos (/cassie/state/low_rate, 200 Hz, or
/cassie/state when the bag has no low-rate state); the terrain boxes are placed from
/downstep/terrain as the bridge places them (`cassie_mujoco_bridge.terrain.ground_boxes`), so
the section is drawn where it was, at the depth it had at each frame. Frames are at a fixed rate
of sim time, each showing the latest state at or before its time; the camera follows the pelvis
from the side (x forward in the picture, from left to right).

- MP4: H.264 (libx264, yuv420p) through PyAV, whose wheel brings its own FFmpeg.
- Gait tiles (the paper's Fig. 9): a strip of snapshots side by side while the pelvis walks over
  the section (from 0.8 m before its start to 0.8 m past its end, evenly spaced in x), or evenly
  over the window without a section.

MuJoCo renders through EGL (MUJOCO_GL=egl unless set); shadows and reflections are off (a
software renderer spends 0.9 s a frame on them, 20-25 ms without; measured on this machine).
"""

from __future__ import annotations

import argparse
import bisect
from dataclasses import dataclass
import math
import os
from pathlib import Path
import sys
import time
import warnings

import numpy as np

LEVEL_SECTION_M = 0.001  # a level section is drawn this far down (see TerrainBoxes) [m]
TILE_MARGIN_M = 0.8  # the tiles start / end this far before / past the section [m]
CAMERA_DISTANCE_M = 3.2
CAMERA_AZIMUTH_DEG = 90.0  # looking along +y: x runs left to right in the picture
CAMERA_ELEVATION_DEG = -10.0
LOOKAT_Z_M = 0.55
STATE_TOPICS = ('/cassie/state/low_rate', '/cassie/state')
TERRAIN_TOPIC = '/downstep/terrain'
EXIT_NO_GL = 3
EXIT_BAD_INPUT = 2


class NoGLContextError(RuntimeError):
    """MuJoCo could not create an OpenGL context (no EGL, no display)."""


@dataclass
class BagStates:
    """What is rendered: times [s], qpos (n, nq), and the terrain over time."""

    t: np.ndarray
    qpos: np.ndarray
    topic: str
    terrain_t: list  # sim times of the TerrainStates [s]
    terrain: list  # (active, x_start, x_end, current_depth) at those times

    def index_at(self, t_s: float) -> int:
        """The latest state at or before t_s (the first one before the first state)."""
        return max(int(np.searchsorted(self.t, t_s, side='right')) - 1, 0)

    def terrain_at(self, t_s: float):
        i = bisect.bisect_right(self.terrain_t, t_s) - 1
        return self.terrain[i] if i >= 0 else None


def read_bag(bag: Path) -> BagStates:
    """The states and the terrain of a bag (decoded with the bag's own schemas, so that bags of
    older CassieState versions render too)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        present = {c.topic: counts.get(i, 0) for i, c in summary.channels.items()}
        topic = next((t for t in STATE_TOPICS if present.get(t)), None)
        if topic is None:
            raise ValueError(
                f'{bag} has no robot state to render (none of {", ".join(STATE_TOPICS)})'
            )
        t, qpos = [], []
        for _, _, _, m in reader.iter_decoded_messages(topics=[topic]):
            s = m.header.stamp
            t.append(s.sec + 1e-9 * s.nanosec)
            qpos.append(m.qpos)
        terrain = []
        if present.get(TERRAIN_TOPIC):
            for _, _, _, m in reader.iter_decoded_messages(topics=[TERRAIN_TOPIC]):
                s = m.header.stamp
                terrain.append((s.sec + 1e-9 * s.nanosec, terrain_fields(m)))
    order = np.argsort(t, kind='stable')
    terrain.sort(key=lambda row: row[0])
    return BagStates(
        t=np.asarray(t)[order],
        qpos=np.asarray(qpos)[order],
        topic=topic,
        terrain_t=[r[0] for r in terrain],
        terrain=[r[1] for r in terrain],
    )


def frame_times(t0: float, t1: float, fps: float) -> np.ndarray:
    """Frame times t0, t0 + 1/fps, ... up to t1 [s]."""
    n = int(math.floor((t1 - t0) * fps + 1e-9)) + 1
    return t0 + np.arange(max(n, 0)) / fps


def tile_times(states: BagStates, t0: float, t1: float, n: int) -> np.ndarray:
    """n snapshot times: the pelvis at evenly spaced x over the section (from TILE_MARGIN_M
    before it, or from where the pelvis was when the section was placed, to TILE_MARGIN_M past
    it), or evenly in time over [t0, t1] without a section in the window."""
    placed = next(
        (
            (tt, s)
            for tt, s in zip(states.terrain_t, states.terrain, strict=True)
            if s[0] and t0 <= tt <= t1 and math.isfinite(s[1])
        ),
        None,
    )
    if placed is not None:  # from the placement on: the section is drawn in every tile
        t0, section = placed
    window = (states.t >= t0) & (states.t <= t1)
    ts, xs = states.t[window], states.qpos[window, 0]
    if placed is not None and len(ts) > 1:
        x_end = section[2] if math.isfinite(section[2]) else section[1] + 0.5
        lo = max(section[1] - TILE_MARGIN_M, float(xs.min()))
        hi = min(x_end + TILE_MARGIN_M, float(xs.max()))
        if hi > lo:
            run_x = np.maximum.accumulate(xs)  # first time the pelvis reaches each x
            idx = np.searchsorted(run_x, np.linspace(lo, hi, n))
            return ts[np.minimum(idx, len(ts) - 1)]
    return np.linspace(t0, t1, n)


def scene_model(model_path: str = ''):
    """The bridge's model: the scene with its floor replaced by the three terrain boxes."""
    from cassie_mujoco_bridge.params import TerrainParams
    from cassie_mujoco_bridge.sim import _build_model, resolve_model_path

    return _build_model(resolve_model_path(model_path), TerrainParams())


class TerrainBoxes:
    """Places the terrain boxes of a `scene_model` as the bridge does, from a TerrainState's
    (active, x_start, x_end, current_depth)."""

    def __init__(self, model):
        from cassie_mujoco_bridge.params import TerrainParams
        from cassie_mujoco_bridge.sim import TERRAIN_GEOMS
        import mujoco

        self.model = model
        p = TerrainParams()
        self.half_length_m, self.thickness_m = p.ground_half_length_m, p.ground_thickness_m
        self.geoms = [
            (n.removeprefix('terrain-'), mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n))
            for n in TERRAIN_GEOMS
        ]

    def place(self, terrain) -> None:
        from cassie_mujoco_bridge.terrain import ground_boxes

        L, T = self.half_length_m, self.thickness_m
        if terrain is None or not terrain[0] or not math.isfinite(terrain[1]):
            boxes = ground_boxes(L, None, None, 0.0)
        else:  # a level section 1 mm down: drawn under the box after it, not z-fighting it
            boxes = ground_boxes(L, terrain[1], terrain[2], max(terrain[3], LEVEL_SECTION_M))
        for name, gid in self.geoms:
            x, top = boxes[name]
            self.model.geom_pos[gid] = (x, 0.0, top - T / 2)


def terrain_fields(m) -> tuple:
    """(active, x_start, x_end, current_depth) of a downstep_msgs/TerrainState."""
    return (bool(m.active), m.x_start, m.x_end, m.current_depth)


class Scene:
    """The bridge's model (robot + terrain boxes) and an offscreen renderer."""

    def __init__(self, width: int, height: int, model_path: str = ''):
        os.environ.setdefault('MUJOCO_GL', 'egl')
        warnings.filterwarnings('ignore', module='glfw')  # GLFWError noise without a display
        try:  # mujoco loads its GL backend at import: a missing one fails here
            import mujoco
        except (ImportError, RuntimeError, AttributeError) as exc:
            raise NoGLContextError(
                f'MuJoCo cannot load MUJOCO_GL={os.environ.get("MUJOCO_GL")}: {exc!r}'
            ) from exc

        self.mj = mujoco
        self.model = scene_model(model_path)
        self.model.vis.quality.offsamples = 4
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
        self.data = mujoco.MjData(self.model)
        self.terrain = TerrainBoxes(self.model)
        try:
            self.renderer = mujoco.Renderer(self.model, height, width)
        except Exception as exc:  # noqa: BLE001 - MuJoCo raises several kinds for this
            raise NoGLContextError(
                f'no OpenGL context (MUJOCO_GL={os.environ.get("MUJOCO_GL")}): {exc}'
            ) from exc
        flags = mujoco.mjtRndFlag
        self._flags = {flags.mjRND_SHADOW: False, flags.mjRND_REFLECTION: False}
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = CAMERA_DISTANCE_M
        self.camera.azimuth = CAMERA_AZIMUTH_DEG
        self.camera.elevation = CAMERA_ELEVATION_DEG

    def render(self, qpos: np.ndarray, terrain) -> np.ndarray:
        """(height, width, 3) uint8 of the robot at qpos on the terrain, camera on the pelvis."""
        mj, d = self.mj, self.data
        d.qpos[:] = qpos
        self.terrain.place(terrain)
        mj.mj_kinematics(self.model, d)
        mj.mj_camlight(self.model, d)
        self.camera.lookat[:] = (float(qpos[0]), float(qpos[1]), LOOKAT_Z_M)
        self.renderer.update_scene(d, self.camera)
        for flag, on in self._flags.items():
            self.renderer.scene.flags[flag] = on
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


class Progress:
    """'rendered 120/300 frames (40 %), 3.1 s' every ~10 % (on one line on a terminal)."""

    def __init__(self, total: int, what: str, stream=sys.stderr):
        self.total, self.what, self.stream = total, what, stream
        self.t0 = time.monotonic()
        self.tty = stream.isatty()
        self.step = max(total // 10, 1)

    def update(self, done: int) -> None:
        if done % self.step and done != self.total:
            return
        text = (
            f'rendered {done}/{self.total} {self.what} ({100 * done / max(self.total, 1):.0f} %),'
            f' {time.monotonic() - self.t0:.1f} s'
        )
        self.stream.write(f'\r{text}' if self.tty else f'{text}\n')
        if self.tty and done == self.total:
            self.stream.write('\n')
        self.stream.flush()


def write_video(frames, out: Path, fps: float, width: int, height: int, total: int) -> int:
    """Encode the frames (iterable of (height, width, 3) uint8) to an H.264 MP4; returns the
    number written."""
    import av

    progress = Progress(total, 'frames')
    n = 0
    with av.open(str(out), mode='w') as container:
        stream = container.add_stream('libx264', rate=round(fps))
        stream.width, stream.height = width, height
        stream.pix_fmt = 'yuv420p'
        stream.options = {'crf': '23', 'preset': 'veryfast'}
        for image in frames:
            frame = av.VideoFrame.from_ndarray(image, format='rgb24')
            for packet in stream.encode(frame):
                container.mux(packet)
            n += 1
            progress.update(n)
        for packet in stream.encode():
            container.mux(packet)
    return n


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='render_bag.py',
        description=(
            'Render a run from its MCAP bag, offscreen with MuJoCo (EGL): an MP4 of the robot '
            'walking (the state of /cassie/state/low_rate or /cassie/state, the terrain of '
            "/downstep/terrain) and the gait tiles of the paper's Fig. 9 (a strip of "
            'snapshots over the downstep). Exit codes: 0 written; 2 bad input (no bag, no '
            f'state in it, an empty window); {EXIT_NO_GL} no OpenGL context (MUJOCO_GL=egl '
            'needs Mesa EGL; on a machine without it, render elsewhere).'
        ),
    )
    p.add_argument('bag', type=Path, help="the run's .mcap bag")
    p.add_argument(
        '--out', type=Path, default=None, help='the MP4 (default: <bag stem>.mp4 beside the bag)'
    )
    p.add_argument(
        '--tiles',
        type=Path,
        default=None,
        help='the gait tiles PNG (default: <bag stem>_tiles.png beside the bag)',
    )
    p.add_argument(
        '--start', type=float, default=None, help="first sim time [s] (default: the bag's)"
    )
    p.add_argument(
        '--end', type=float, default=None, help="last sim time [s] (default: the bag's)"
    )
    p.add_argument(
        '--fps', type=float, default=30.0, help='frames per second of sim time (default 30)'
    )
    p.add_argument(
        '--size', default='640x360', help='video size WIDTHxHEIGHT, even (default 640x360)'
    )
    p.add_argument(
        '--n-tiles', type=int, default=8, help='snapshots in the gait tiles (default 8)'
    )
    p.add_argument('--no-video', action='store_true', help='write only the tiles')
    p.add_argument('--no-tiles', action='store_true', help='write only the video')
    return p


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise ValueError(f'--size {text!r} is not WIDTHxHEIGHT') from None
    if w < 16 or h < 16 or w % 2 or h % 2:
        raise ValueError(f'--size {text!r}: width and height must be even and >= 16')
    return w, h


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        width, height = _size(args.size)
    except ValueError as exc:
        parser.error(str(exc))
    if not args.fps > 0:
        parser.error(f'--fps must be > 0, got {args.fps}')
    if args.n_tiles < 1:
        parser.error(f'--n-tiles must be >= 1, got {args.n_tiles}')
    if args.no_video and args.no_tiles:
        parser.error('--no-video and --no-tiles: nothing to write')
    if not args.bag.is_file():
        print(f'render_bag.py: {args.bag}: no such bag', file=sys.stderr)
        return EXIT_BAD_INPUT
    out = args.out or args.bag.with_suffix('.mp4')
    tiles = args.tiles or args.bag.with_name(f'{args.bag.stem}_tiles.png')
    try:
        states = read_bag(args.bag)
    except Exception as exc:  # noqa: BLE001 - a bag that cannot be read is bad input
        print(f'render_bag.py: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    t0 = states.t[0] if args.start is None else args.start
    t1 = states.t[-1] if args.end is None else args.end
    if not (t1 > t0 and t0 <= states.t[-1] and t1 >= states.t[0]):
        print(
            f'render_bag.py: the window [{t0:.3f}, {t1:.3f}] s is empty or outside the bag '
            f'({states.t[0]:.3f} to {states.t[-1]:.3f} s of {states.topic})',
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    try:
        scene = Scene(width, height)
    except NoGLContextError as exc:
        print(
            f'render_bag.py: cannot render: {exc}. MuJoCo renders offscreen through EGL '
            '(Mesa: libegl1, libgl1-mesa-dri) or a display (MUJOCO_GL=glfw); neither works '
            'here.',
            file=sys.stderr,
        )
        return EXIT_NO_GL
    try:
        if not args.no_video:
            times = frame_times(t0, t1, args.fps)

            def frames():
                for t in times:
                    i = states.index_at(t)
                    yield scene.render(states.qpos[i], states.terrain_at(states.t[i]))

            n = write_video(frames(), out, args.fps, width, height, len(times))
            print(
                f'render_bag.py: wrote {out} ({n} frames, {t0:.2f}-{t1:.2f} s at {args.fps:g} fps)'
            )
        if not args.no_tiles:
            write_tiles(scene, states, t0, t1, args.n_tiles, tiles, height)
    finally:
        scene.close()
    return 0


def write_tiles(scene: Scene, states: BagStates, t0, t1, n: int, out: Path, height: int) -> None:
    """The gait tiles: n snapshots (the middle half of each rendered frame) side by side."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    times = tile_times(states, t0, t1, n)
    progress = Progress(len(times), 'tiles')
    strips = []
    for k, t in enumerate(times):
        i = states.index_at(t)
        image = scene.render(states.qpos[i], states.terrain_at(states.t[i]))
        w = image.shape[1]
        strips.append(image[:, w // 4 : w - w // 4])
        progress.update(k + 1)
    plt.imsave(out, np.concatenate(strips, axis=1))
    print(
        f'render_bag.py: wrote {out} ({len(times)} tiles at t = '
        + ', '.join(f'{t:.2f}' for t in times)
        + ' s)'
    )
