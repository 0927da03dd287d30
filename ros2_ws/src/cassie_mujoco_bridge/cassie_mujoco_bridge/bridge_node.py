"""bridge_node: CassieSim at 2 kHz behind the topics of GRAPH.md (wiring only).

/clock and /cassie/state every tick (CDR bytes), the low-rate state and the ground-truth topics
at their rates, the terrain and the downstep events; /cassie/torque_command (bytes),
/cassie/release and /downstep/inject come in. When to step (lockstep strict or pipelined,
realtime, watchdog, which commands count) is decided by `scheduler.Scheduler`.
"""

from __future__ import annotations

import sys
import time

from downstep_common import cdr
from downstep_common.ros import (
    DEFAULT_QOS,
    LATCHED_QOS,
    SINGLE_QOS,
    declare_parameters,
    lockstep_qos,
    run_node,
)
from downstep_msgs.msg import CassieState, DownstepEvent, TerrainState, TorqueCommand
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

from . import conversions as conv
from .params import BridgeParams
from .peaks import WindowPeak
from .run_stats import StepTimes, summary_line, write_stats
from .scheduler import Scheduler
from .sim import CassieSim
from .terrain import Kind


class BridgeNode(Node):
    """CassieSim behind the topics of GRAPH.md."""

    NODE_NAME = 'bridge_node'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.p = p = declare_parameters(self, BridgeParams())
        self.log = self.get_logger()
        self.sim = sim = CassieSim(p.sim, p.terrain)
        self.log.info(
            f'model {sim.model_path}; mode {p.mode}; release at '
            f'{p.release_after_s if p.release_after_s >= 0 else "never (topic only)"} s'
        )
        self.fill = conv.MessageFiller(
            sim.dt, sim.joint_names, sim.joint_qpos_adr, sim.joint_dof_adr, sim.joint_actuator
        )
        self.cdr = conv.CdrWriter(sim.dt, sim.model.nq, sim.model.nv)  # per-tick fast path
        self.sched = Scheduler(p, sim.dt)
        self.n_low, self.n_truth, self.n_terrain = (
            p.decimation(r) for r in ('low_rate_hz', 'ground_truth_rate_hz', 'terrain_rate_hz')
        )
        pub = self.create_publisher
        self.pub_clock = pub(Clock, '/clock', SINGLE_QOS)
        lockstep = lockstep_qos(p.command_latency_ticks)
        self.pub_state = pub(CassieState, '/cassie/state', lockstep)
        self.pub_low = pub(CassieState, '/cassie/state/low_rate', DEFAULT_QOS)
        self.pub_force_peak = pub(Vector3Stamped, '/cassie/foot_force_peak', DEFAULT_QOS)
        self.force_peak = WindowPeak(2)  # vertical foot forces since the last low-rate state
        self.pub_odom = pub(Odometry, '/cassie/odom', DEFAULT_QOS)
        self.pub_joints = pub(JointState, '/cassie/joint_states', DEFAULT_QOS)
        self.pub_wrench = tuple(
            pub(WrenchStamped, f'/cassie/foot_wrench/{side}', DEFAULT_QOS)
            for side in ('left', 'right')
        )
        self.pub_announce = pub(DownstepEvent, '/downstep/announce', LATCHED_QOS)
        self.pub_terrain = pub(TerrainState, '/downstep/terrain', DEFAULT_QOS)
        self.create_subscription(
            TorqueCommand, '/cassie/torque_command', self.on_command, lockstep, raw=True
        )
        self.create_subscription(Empty, '/cassie/release', self.on_release, SINGLE_QOS)
        self.create_subscription(DownstepEvent, '/downstep/inject', self.on_inject, DEFAULT_QOS)
        self.step_times = StepTimes()
        self.terrain_version = -1
        self.mj_warnings: dict[str, int] = {}
        self.t_wall0 = time.monotonic()
        self.publish_tick()

    # --- stepping and publishing ---------------------------------------------------------

    def step(self, torque, n: int = 1) -> None:
        """Step n ticks: release when due, step, handle terrain changes, publish."""
        sim = self.sim
        for _ in range(n):
            if sim.held and 0.0 <= self.p.release_after_s <= sim.t_s:
                sim.release()
                self.log.info(f'pelvis released at t = {sim.t_s:.4f} s (release_after_s)')
            sim.step(torque)
            self.step_times.mark()
            for ch in sim.pop_terrain_changes():
                self.on_terrain_change(ch)
            self.publish_tick()

    def publish_tick(self) -> None:
        sim, fill, k = self.sim, self.fill, self.sim.tick
        obs = sim.observation()
        self.pub_clock.publish(self.cdr.clock_bytes(k))
        state = self.cdr.state_bytes(obs)
        self.pub_state.publish(state)
        self.force_peak.add(obs.wrench_feet_in_world[:, 2])
        if k % self.n_low == 0:
            self.pub_low.publish(state)
            self.pub_force_peak.publish(fill.fill_force_peak(k, self.force_peak.take()))
        if k % self.n_truth == 0:
            self.pub_odom.publish(fill.fill_odom(obs))
            self.pub_joints.publish(fill.fill_joints(obs))
            for pub, msg in zip(self.pub_wrench, fill.fill_wrenches(obs), strict=True):
                pub.publish(msg)
        if k % self.n_terrain == 0:
            self.check_warnings()
        if k % self.n_terrain == 0 or sim.terrain.geometry_version != self.terrain_version:
            self.terrain_version = sim.terrain.geometry_version
            self.pub_terrain.publish(fill.fill_terrain(sim.terrain.status(), k))
        self.sched.published(time.monotonic())

    def check_warnings(self) -> None:
        w = self.sim.warnings()
        if w != self.mj_warnings:
            self.log.error(
                f'MuJoCo warnings at t = {self.sim.t_s:.4f} s: {w} (a diverged '
                'state is reset by MuJoCo: the run is no longer meaningful)'
            )
            self.mj_warnings = w

    # --- callbacks -------------------------------------------------------------------------

    def on_command(self, raw: bytes) -> None:
        sim = self.sim
        try:
            tick, tau = cdr.decode_command(raw)
            why = 'its torques are not finite'
        except ValueError as e:  # not a TorqueCommand: counted as a bad command
            tick, tau, why = -1, None, str(e)
        ok = tau is not None and cdr.torque_is_finite(tau)
        d = self.sched.on_command(tick, tau if ok else None, time.monotonic(), sim.tick)
        if d.bad:
            self.log.warn(f'command for tick {tick} ignored: {why}', throttle_duration_sec=1.0)
        if d.left_damping:
            sim.set_damping(False)
            self.log.info(
                f'fresh command for tick {tick} at t = {sim.t_s:.4f} s: leaving damping mode'
            )
        if d.first:
            self.log.info(f'first command (tick {tick}); stepping')
        self.step(self.sched.torque, d.steps)

    def on_release(self, _msg: Empty) -> None:
        if self.sim.held:
            self.sim.release()
            self.log.info(f'pelvis released at t = {self.sim.t_s:.4f} s (/cassie/release)')

    def on_inject(self, msg: DownstepEvent) -> None:
        req = conv.request_from_event(msg)
        d = self.sim.inject(req)
        what = (
            f'downstep kind={req.kind} depth={req.depth_m!r} length={req.length_m!r} '
            f'x_start={req.x_start_m!r}'
        )
        if not d.accepted:
            self.log.warn(f'{what} REJECTED: {d.reason}')
            return
        self.log.info(f'{what} accepted: {d.reason}')
        if d.section is not None:
            self.after_placement(d.section)

    def on_terrain_change(self, ch) -> None:
        t = f't = {ch.t_s:.4f} s'
        if ch.what == 'placed':
            self.log.info(f'{t}: placed {ch.reason}')
            self.after_placement(ch.section)
        elif ch.what == 'placement_rejected':
            self.log.warn(f'{t}: automatic placement REJECTED: {ch.reason}; terrain unchanged')
        elif ch.what == 'dropped':
            self.log.info(
                f'{t}: unplanned section dropped by {ch.section.depth_m:g} m ({ch.reason})'
            )
        elif ch.what == 'passed':
            self.log.info(f'{t}: the robot passed the section {ch.reason}'.rstrip())

    def after_placement(self, section) -> None:
        sim, fill = self.sim, self.fill
        if section.kind is Kind.PLANNED:
            self.pub_announce.publish(conv.announce_event(section, fill.stamp_ns(sim.tick)))
        self.pub_terrain.publish(fill.fill_terrain(sim.terrain.status(), sim.tick))
        self.terrain_version = sim.terrain.geometry_version

    # --- the loop (downstep_common.ros.run_node) ------------------------------------------

    def poll(self, now: float) -> None:
        """Discovery re-publication, watchdog, and wall-clock stepping (realtime, damping)."""
        d = self.sched.poll(now, self.sim.tick)
        if d.republish:
            self.publish_tick()  # discovery: state k again until the first command
        if d.watchdog_s is not None:
            self.sim.set_damping(True)
            self.log.warn(
                f'watchdog: no command for {d.watchdog_s:.3f} s (limit '
                f'{self.sched.watchdog_s} s) at t = {self.sim.t_s:.4f} s: damping mode, '
                'commands ignored until a fresh one arrives'
            )
        self.step(self.sched.torque, d.steps)

    def timeout_s(self, now: float) -> float:
        """How long spin_once may block before poll() has work."""
        return self.sched.timeout_s(now)

    spin_timeout_s = timeout_s

    def after_spin(self, now: float) -> bool:
        self.poll(now)
        if self.sched.stop_due(self.sim.tick):
            self.log.info(f'max_sim_time_s = {self.p.max_sim_time_s} s reached')
            return False
        return True

    def summary(self) -> str:
        s = self.sim
        wall = time.monotonic() - self.t_wall0
        return summary_line(s.tick, s.t_s, wall, self.step_times.stats(s.dt), self.sched.stats)

    periodic_summary = summary

    def write_stats(self) -> None:
        """The run's statistics as JSON at stats_path (for scripts/bench_loop.py)."""
        write_stats(
            self.p.stats_path,
            mode=self.p.mode,
            command_latency_ticks=self.sched.latency,
            ticks=self.sim.tick,
            sim_time_s=self.sim.t_s,
            wall_s=time.monotonic() - self.t_wall0,
            **self.step_times.stats(self.sim.dt),
            **self.sched.stats,
        )

    def shutdown(self) -> None:
        self.write_stats()
        self.sim.close()


def main(args=None) -> int:
    return run_node(BridgeNode, args)


if __name__ == '__main__':
    sys.exit(main())
