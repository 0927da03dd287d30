#!/usr/bin/env python3
"""Stepping speed of the bridge alone (CassieSim.step + observation + conversion) vs mj_step.

One run, same physics: phase 1 runs CassieSim for N ticks (pelvis held, a joint PD toward the
keyframe computed outside the timed region) and records every tick's ctrl and xfrc_applied;
phase 2 replays exactly those inputs on a fresh MjData of the same model with bare mj_step.
Prints per-tick medians and p99 [us] and ticks per wall second. The conversion is the node's:
CDR bytes of /clock and /cassie/state every tick, the 200 Hz messages every 10 ticks. Nothing is
published unless --publish (timed apart: rclpy publish() to no subscriber).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time

from cassie_mujoco_bridge.params import SimParams
from cassie_mujoco_bridge.sim import CassieSim
import mujoco
import numpy as np


def stats(us: np.ndarray) -> dict:
    return {
        'median_us': round(float(np.median(us)), 1),
        'p99_us': round(float(np.percentile(us, 99)), 1),
        'ticks_per_s': round(1e6 / float(np.mean(us)), 0),
    }


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument('--ticks', type=int, default=10000, help='ticks per phase (default 10000)')
    ap.add_argument(
        '--model',
        default='project',
        help="'project', 'reference' or a path to an MJCF scene (default project)",
    )
    ap.add_argument(
        '--release-at',
        type=float,
        default=-1.0,
        help='release the pelvis hold at this sim time [s]; < 0: stay held '
        '(standing, four foot contacts; the default)',
    )
    ap.add_argument(
        '--no-conversion',
        action='store_true',
        help='do not time the ROS message conversion (no ROS environment needed)',
    )
    ap.add_argument(
        '--publish',
        action='store_true',
        help='also publish /clock and /cassie/state every tick (and the 200 Hz '
        'topics) with rclpy, to no subscriber, on ROS_DOMAIN_ID (timed apart)',
    )
    ap.add_argument('--json', default=None, help='also write the figures to this JSON file')
    args = ap.parse_args()

    fill = None
    if not args.no_conversion:
        try:
            from cassie_mujoco_bridge.conversions import CdrWriter, MessageFiller
        except ImportError as e:
            print(
                f'bench_bridge: cannot import the ROS messages ({e}); source scripts/env.sh '
                'or pass --no-conversion',
                file=sys.stderr,
            )
            return 2

    sim = CassieSim(SimParams(model_path=args.model))
    m = sim.model
    if not args.no_conversion:
        fill = MessageFiller(
            sim.dt, sim.joint_names, sim.joint_qpos_adr, sim.joint_dof_adr, sim.joint_actuator
        )
        cdr = CdrWriter(sim.dt, m.nq, m.nv)
    pubs = None
    if args.publish:
        if fill is None:
            print('bench_bridge: --publish needs the conversion', file=sys.stderr)
            return 2
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        rclpy.init()
        node = rclpy.create_node('bench_bridge')
        rel = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        rel10 = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        pubs = [
            node.create_publisher(type(msg), topic, q)
            for msg, topic, q in (
                (fill.clock, '/bench/clock', rel),
                (fill.state, '/bench/state', rel),
                (fill.odom, '/bench/odom', rel10),
                (fill.joints, '/bench/joints', rel10),
                (fill.wrenches[0], '/bench/wrench_left', rel10),
                (fill.wrenches[1], '/bench/wrench_right', rel10),
            )
        ]
    t_pub = np.zeros(args.ticks)
    idx = sim.idx
    q_home = sim.data.qpos[idx.actuated_qpos].copy()
    kp = np.tile([200.0, 200.0, 200.0, 200.0, 40.0], 2)
    kd = np.tile([8.0, 8.0, 8.0, 8.0, 1.0], 2)
    n = args.ticks
    ctrl_log = np.zeros((n, m.nu))
    xfrc_log = np.zeros((n, m.nbody, 6))
    t_step, t_obs, t_conv = np.zeros(n), np.zeros(n), np.zeros(n)
    pc = time.perf_counter
    for k in range(n):
        if 0.0 <= args.release_at <= sim.t_s and sim.held:
            sim.release()
        tau = (
            kp * (q_home - sim.data.qpos[idx.actuated_qpos]) - kd * sim.data.qvel[idx.actuated_dof]
        )
        t0 = pc()
        sim.step(tau)
        t1 = pc()
        obs = sim.observation()
        t2 = pc()
        if fill is not None:  # as bridge_node: CDR bytes per tick, messages at 200 Hz
            clock_b = cdr.clock_bytes(obs.tick)
            state_b = cdr.state_bytes(obs)
            if obs.tick % 10 == 0:
                fill.fill_odom(obs)
                fill.fill_joints(obs)
                fill.fill_wrenches(obs)
        t3 = pc()
        if pubs is not None:
            pubs[0].publish(clock_b)
            pubs[1].publish(state_b)
            if obs.tick % 10 == 0:
                pubs[2].publish(fill.odom)
                pubs[3].publish(fill.joints)
                pubs[4].publish(fill.wrenches[0])
                pubs[5].publish(fill.wrenches[1])
            t_pub[k] = pc() - t3
        t_step[k], t_obs[k], t_conv[k] = t1 - t0, t2 - t1, t3 - t2
        ctrl_log[k] = sim.data.ctrl
        xfrc_log[k] = sim.data.xfrc_applied
    ncon_end = sim.data.ncon

    # Phase 2: the same inputs on bare mj_step.
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, sim._key)
    mujoco.mj_forward(m, d)
    t_raw = np.zeros(n)
    for k in range(n):
        d.ctrl[:] = ctrl_log[k]
        d.xfrc_applied[:] = xfrc_log[k]
        t0 = pc()
        mujoco.mj_step(m, d)
        t_raw[k] = pc() - t0
    same = bool(np.allclose(d.qpos, sim.data.qpos, atol=1e-9))

    us = 1e6
    total = (t_step + t_obs + t_conv) * us
    report = {
        'ticks': n,
        'model': sim.model_path,
        'held': sim.held,
        'ncon_at_end': int(ncon_end),
        'raw_mj_step': stats(t_raw * us),
        'bridge_tick': stats(total),
        'sim_step': stats(t_step * us),
        'observation': stats(t_obs * us),
        'conversion': stats(t_conv * us) if fill is not None else None,
        'publish': stats(t_pub * us) if pubs is not None else None,
        'overhead_over_raw_median_us': round(float(np.median(total) - np.median(t_raw * us)), 1),
        'replay_matches': same,
        'load_average': [round(x, 2) for x in os.getloadavg()],
    }
    w = 14
    print(
        f'bench_bridge: {n} ticks, model {sim.model_path}, '
        f'{"held" if sim.held else "released"}, load {report["load_average"]}'
    )
    print(f'{"":{w}} {"median us":>10} {"p99 us":>10} {"ticks/s":>10}')
    for key in ('raw_mj_step', 'bridge_tick', 'sim_step', 'observation', 'conversion', 'publish'):
        s = report[key]
        if s is not None:
            print(f'{key:{w}} {s["median_us"]:>10} {s["p99_us"]:>10} {s["ticks_per_s"]:>10.0f}')
    print(
        f'bridge overhead over bare mj_step (medians): '
        f'{report["overhead_over_raw_median_us"]} us per tick; replay reproduced the run: '
        f'{same}'
    )
    if pubs is not None:
        print('(publish is not part of bridge_tick: rclpy publish() to no subscriber)')
        node.destroy_node()
        rclpy.try_shutdown()
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
