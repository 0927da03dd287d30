"""MuJoCo's passive viewer on the bridge's model, following a running graph (run_downstep
--viewer).

A process of its own (the simulation is not touched, so the closed loop stays what it is): it
loads the bridge's model (`render.scene_model`: the scene with the three terrain boxes), takes
the qpos of every /cassie/state/low_rate (200 Hz of sim time) and the terrain of every
/downstep/terrain, and shows them. The viewer needs a display: without DISPLAY or
WAYLAND_DISPLAY it says so and exits 2 before anything starts (`display_problem`); a display
that cannot be opened (GLFW does not initialise) is exit 3. Closing the window ends this process
only, not the run.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

EXIT_NO_DISPLAY = 2
EXIT_VIEWER_FAILED = 3
STATE_TOPIC = '/cassie/state/low_rate'
TERRAIN_TOPIC = '/downstep/terrain'


def display_problem(env=None) -> str | None:
    """Why no viewer window can open here, or None if a display is set."""
    env = os.environ if env is None else env
    if env.get('DISPLAY') or env.get('WAYLAND_DISPLAY'):
        return None
    return (
        "no display: neither DISPLAY nor WAYLAND_DISPLAY is set, so MuJoCo's viewer cannot "
        'open a window here; record the run and render it offscreen instead: '
        'scripts/render_bag.py BAG'
    )


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(
        prog='python -m downstep_tools.viewer',
        description=(
            "MuJoCo's passive viewer on the bridge's model, following the graph on this "
            f'ROS_DOMAIN_ID ({STATE_TOPIC}, {TERRAIN_TOPIC}). Exit codes: 0 window closed or '
            f'stopped; {EXIT_NO_DISPLAY} no display; {EXIT_VIEWER_FAILED} the viewer could not '
            'open.'
        ),
    ).parse_args(argv)
    problem = display_problem()
    if problem:
        print(f'viewer: {problem}', file=sys.stderr)
        return EXIT_NO_DISPLAY
    os.environ.setdefault('MUJOCO_GL', 'glfw')
    import warnings

    import glfw

    warnings.filterwarnings('ignore', module='glfw')
    if not glfw.init():  # mujoco.viewer would exit(1) with 'could not initialize GLFW'
        shown = os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')
        print(
            f'viewer: the display {shown!r} cannot be opened (GLFW failed to initialise): no '
            "window for MuJoCo's viewer; render a bag offscreen instead: scripts/render_bag.py",
            file=sys.stderr,
        )
        return EXIT_VIEWER_FAILED
    import mujoco
    import mujoco.viewer

    from downstep_tools.render import TerrainBoxes, scene_model, terrain_fields

    model = scene_model()
    data = mujoco.MjData(model)
    terrain = TerrainBoxes(model)
    try:
        # the panels hidden (Tab and Shift+Tab show them): the view is the robot
        handle = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
    except Exception as exc:  # noqa: BLE001 - GLFW / GL failures come in several kinds
        print(f"viewer: MuJoCo's viewer could not open a window: {exc!r}", file=sys.stderr)
        return EXIT_VIEWER_FAILED

    from cassie_description.constants import PELVIS_BODY
    from downstep_common import ros
    from downstep_common.cdr import StateDecoder
    from downstep_msgs.msg import CassieState, TerrainState

    from downstep_tools.render import CAMERA_AZIMUTH_DEG, CAMERA_DISTANCE_M, CAMERA_ELEVATION_DEG

    with handle.lock():  # follow the pelvis from the side, as render_bag.py's camera
        handle.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        handle.cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PELVIS_BODY)
        handle.cam.distance = CAMERA_DISTANCE_M
        handle.cam.azimuth = CAMERA_AZIMUTH_DEG
        handle.cam.elevation = CAMERA_ELEVATION_DEG
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    latest = {'qpos': None, 'terrain': None}
    decoder = StateDecoder()
    stop = {'flag': False}
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.update(flag=True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('viewer')
    node.create_subscription(
        CassieState,
        STATE_TOPIC,
        lambda raw: latest.update(qpos=decoder.decode(raw).qpos),
        ros.DEFAULT_QOS,
        raw=True,
    )
    node.create_subscription(
        TerrainState,
        TERRAIN_TOPIC,
        lambda m: latest.update(terrain=terrain_fields(m)),
        ros.DEFAULT_QOS,
    )
    try:
        while handle.is_running() and not stop['flag']:
            rclpy.spin_once(node, timeout_sec=0.02)
            if latest['qpos'] is None:
                continue
            with handle.lock():
                data.qpos[:] = latest['qpos']
                terrain.place(latest['terrain'])
                mujoco.mj_forward(model, data)
            handle.sync()
            latest['qpos'] = None
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if stop['flag']:
            # Stopped by the run (SIGINT/SIGTERM) with the window open: closing it from here
            # races the viewer's render thread (GLXBadDrawable under Xvfb, then a hang until
            # SIGKILL); the process ends at once instead and the window goes with it.
            sys.stdout.flush()
            os._exit(0)
        handle.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
