"""Bridge node: steps CassieSim at 2 kHz (lockstep or realtime), publishes the graph's topics.

Thin ROS layer around `sim.CassieSim` (see GRAPH.md and the README's `## Bridge node`): /clock and
/cassie/state every tick, the low-rate state and ground-truth topics at their rates, the terrain
and the downstep events; torque commands, /cassie/release and /downstep/inject come in.

Lockstep: tick k is stepped with the command answering state k - L, L = command_latency_ticks.
L = 0 (strict): state k is published, the bridge waits for command k, steps. L = 1 (pipelined):
state k is published, then tick k is stepped with command k - 1 while the controller computes
command k from state k, on the other core (as on a robot, where sensing and actuation
overlap); still deterministic. Where state k - L does not exist (the first ticks, and after a
damping episode), the first accepted command is used for the missing ones.
"""

from __future__ import annotations

from array import array
import json
import math
import signal
import sys
import time

from downstep_msgs.msg import CassieState, DownstepEvent, TerrainState, TorqueCommand
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

from . import conversions as conv
from .params import BridgeParams
from .peaks import WindowPeak
from .sim import MODE_DAMPING, CassieSim
from .terrain import Kind

NODE_NAME = 'bridge_node'


def qos(depth: int, transient_local: bool = False) -> QoSProfile:
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE
        ),
    )


def declare_params(node: Node, defaults: BridgeParams) -> BridgeParams:
    """Declare every field of BridgeParams (dotted names) and build the validated parameters.

    Dynamic typing, so that an integer in the YAML is accepted for a float; a parameter in the
    params file that the bridge does not know is an error (a typo would otherwise be ignored).
    """
    flat = defaults.to_flat()
    for name, value in flat.items():
        node.declare_parameter(name, value, ParameterDescriptor(dynamic_typing=True))
    overrides = set(getattr(node, '_parameter_overrides', {}))
    unknown = sorted(overrides - set(flat) - {'use_sim_time'})
    if unknown:
        raise ValueError(f'unknown parameter(s) {unknown}; accepted: {sorted(flat)}')
    return BridgeParams.from_flat({n: node.get_parameter(n).value for n in flat})


class BridgeNode(Node):
    """CassieSim behind the topics of GRAPH.md."""

    def __init__(self):
        super().__init__(NODE_NAME)
        self.p = p = declare_params(self, BridgeParams())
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
        self.n_low = p.decimation('low_rate_hz')
        self.n_truth = p.decimation('ground_truth_rate_hz')
        self.n_terrain = p.decimation('terrain_rate_hz')

        self.pub_clock = self.create_publisher(Clock, '/clock', qos(1))
        # keep_last 1; 2 when pipelined (see step_lockstep)
        self.pub_state = self.create_publisher(
            CassieState, '/cassie/state', qos(1 + p.command_latency_ticks)
        )
        self.pub_low = self.create_publisher(CassieState, '/cassie/state/low_rate', qos(10))
        self.pub_force_peak = self.create_publisher(
            Vector3Stamped, '/cassie/foot_force_peak', qos(10)
        )
        self.force_peak = WindowPeak(2)  # vertical foot forces since the last low-rate state
        self.pub_odom = self.create_publisher(Odometry, '/cassie/odom', qos(10))
        self.pub_joints = self.create_publisher(JointState, '/cassie/joint_states', qos(10))
        self.pub_wrench = (
            self.create_publisher(WrenchStamped, '/cassie/foot_wrench/left', qos(10)),
            self.create_publisher(WrenchStamped, '/cassie/foot_wrench/right', qos(10)),
        )
        self.pub_announce = self.create_publisher(
            DownstepEvent, '/downstep/announce', qos(10, transient_local=True)
        )
        self.pub_terrain = self.create_publisher(TerrainState, '/downstep/terrain', qos(10))
        # keep_last 1; 2 when pipelined: the controller may answer state k + 1 before the
        # command of state k is taken
        self.create_subscription(
            TorqueCommand,
            '/cassie/torque_command',
            self.on_command,
            qos(1 + p.command_latency_ticks),
        )
        self.create_subscription(Empty, '/cassie/release', self.on_release, qos(1))
        self.create_subscription(DownstepEvent, '/downstep/inject', self.on_inject, qos(10))

        self.lockstep = p.mode == 'lockstep'
        self.latency = p.command_latency_ticks if self.lockstep else 0
        # Lockstep: tick k needs the command of state max(base_tick, k - latency); `resync`
        # (at start and after damping) accepts a command for any of the last `latency` states
        # and restarts the pipeline from it.
        self.base_tick = 0
        self.resync = True
        self.t_steps = array('d')  # wall time (perf_counter) after every step [s]
        self.watchdog_s = p.watchdog_lockstep_s if self.lockstep else p.watchdog_realtime_s
        self.torque = None  # latest accepted command's torques (realtime)
        self.torque_tick = -1  # tick that command answered
        self.got_command = False
        self.t_last_command = math.inf  # wall time of the last accepted command
        self.t_last_publish = -math.inf  # wall time of the last state publication (discovery)
        self.terrain_version = -1
        # late_ticks: realtime ticks stepped with a command that answers an older state than the
        # current one; stale_ticks: older than the previous one (more than one tick of delay).
        self.stats = dict(
            ignored_commands=0,
            bad_commands=0,
            late_ticks=0,
            stale_ticks=0,
            overruns=0,
            watchdog_trips=0,
        )
        self.mj_warnings: dict[str, int] = {}
        self.t_wall0 = time.monotonic()
        self.t_next = math.nan  # realtime: wall time of the next tick
        self.publish_tick()

    # --- stepping ------------------------------------------------------------------------------

    def step(self, torque) -> None:
        """Release when due, step the simulation once, handle terrain changes, publish."""
        sim = self.sim
        if sim.held and 0.0 <= self.p.release_after_s <= sim.t_s:
            sim.release()
            self.log.info(f'pelvis released at t = {sim.t_s:.4f} s (release_after_s)')
        sim.step(torque)
        self.t_steps.append(time.perf_counter())
        for ch in sim.pop_terrain_changes():
            self.on_terrain_change(ch)
        self.publish_tick()

    def publish_tick(self) -> None:
        sim, fill = self.sim, self.fill
        k = sim.tick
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
            left, right = fill.fill_wrenches(obs)
            self.pub_wrench[0].publish(left)
            self.pub_wrench[1].publish(right)
        if k % self.n_terrain == 0:
            self.check_warnings()
        if k % self.n_terrain == 0 or sim.terrain.geometry_version != self.terrain_version:
            self.terrain_version = sim.terrain.geometry_version
            self.pub_terrain.publish(fill.fill_terrain(sim.terrain.status(), k))
        self.t_last_publish = time.monotonic()

    def check_warnings(self) -> None:
        w = self.sim.warnings()
        if w != self.mj_warnings:
            self.log.error(
                f'MuJoCo warnings at t = {self.sim.t_s:.4f} s: {w} (a diverged '
                'state is reset by MuJoCo: the run is no longer meaningful)'
            )
            self.mj_warnings = w

    # --- callbacks -----------------------------------------------------------------------------

    def on_command(self, msg: TorqueCommand) -> None:
        sim = self.sim
        tau = conv.torque_from_command(msg)
        if tau is None:
            self.stats['bad_commands'] += 1
            self.log.warn(
                f'command for tick {msg.tick} ignored: its torques are not finite',
                throttle_duration_sec=1.0,
            )
            return
        now = time.monotonic()
        if sim.mode == MODE_DAMPING:
            # A fresh command (answering one of the last ticks) ends damping mode; in lockstep
            # the bridge then waits again for the command of its current tick.
            if msg.tick + self.p.realtime_max_catchup_ticks < sim.tick:
                self.stats['ignored_commands'] += 1
                return
            sim.set_damping(False)
            self.t_last_command = now
            self.log.info(
                f'fresh command for tick {msg.tick} at t = {sim.t_s:.4f} s: leaving damping mode'
            )
        if self.lockstep:
            if self.resync and sim.tick - self.latency <= msg.tick <= sim.tick:
                self.base_tick = int(msg.tick)
                self.resync = False
            if msg.tick != self.needed_tick():
                self.stats['ignored_commands'] += 1  # duplicate or stale answer
                return
        if not self.got_command:
            self.got_command = True
            self.log.info(f'first command (tick {msg.tick}); stepping')
            if not self.lockstep:
                self.t_next = now
        self.t_last_command = now
        self.torque, self.torque_tick = tau, int(msg.tick)
        if self.lockstep:
            self.step_lockstep()

    def needed_tick(self) -> int:
        """Lockstep: the state whose command steps the current tick."""
        return max(self.base_tick, self.sim.tick - self.latency)

    def stop_due(self) -> bool:
        return 0.0 <= self.p.max_sim_time_s <= self.sim.t_s

    def step_lockstep(self) -> None:
        """Step every tick the command in hand is for: one; two at a pipeline (re)start with
        latency 1 (the state before does not exist or went unanswered), which is why the state
        topic then has a depth of 2 (a controller that has not taken state k + 1 yet when state
        k + 2 comes must not lose it)."""
        while (
            self.torque_tick == self.needed_tick()
            and self.sim.mode != MODE_DAMPING
            and not self.stop_due()
        ):
            self.step(self.torque)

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
        if section.kind is Kind.PLANNED:
            self.pub_announce.publish(
                conv.announce_event(section, self.fill.stamp_ns(self.sim.tick))
            )
        self.pub_terrain.publish(self.fill.fill_terrain(self.sim.terrain.status(), self.sim.tick))
        self.terrain_version = self.sim.terrain.geometry_version

    # --- the loop's periodic work --------------------------------------------------------------

    def poll(self, now: float) -> None:
        """Discovery re-publication, watchdog, and (realtime or damping) wall-clock stepping."""
        sim, p = self.sim, self.p
        if not self.got_command:
            if now - self.t_last_publish >= p.discovery_period_s:
                self.publish_tick()  # discovery: state k again until the first command
            return
        if sim.mode != MODE_DAMPING and now - self.t_last_command > self.watchdog_s:
            sim.set_damping(True)
            self.resync = True
            self.stats['watchdog_trips'] += 1
            self.log.warn(
                f'watchdog: no command for {now - self.t_last_command:.3f} s '
                f'(limit {self.watchdog_s} s) at t = {sim.t_s:.4f} s: damping mode, '
                'commands ignored until a fresh one arrives'
            )
            self.t_next = now
        if self.lockstep and sim.mode != MODE_DAMPING:
            return
        # Wall-clock stepping: realtime mode, or lockstep in damping mode.
        if math.isnan(self.t_next):
            self.t_next = now
        n = 0
        while now >= self.t_next and n < p.realtime_max_catchup_ticks:
            if not self.lockstep and self.torque_tick < sim.tick:
                self.stats['late_ticks'] += 1  # stepping on a command for an older state
                if self.torque_tick < sim.tick - 1:
                    self.stats['stale_ticks'] += 1
            self.step(self.torque)
            self.t_next += sim.dt
            n += 1
        if now - self.t_next > p.realtime_max_catchup_ticks * sim.dt:
            self.stats['overruns'] += 1
            self.t_next = now

    def timeout_s(self, now: float) -> float:
        """How long spin_once may block before poll() has work."""
        if not self.got_command:
            return max(0.0, min(0.01, self.t_last_publish + self.p.discovery_period_s - now))
        if self.lockstep and self.sim.mode != MODE_DAMPING:
            return 0.01
        return max(0.0, min(0.01, self.t_next - now))

    def tick_wall_stats(self) -> dict:
        """Wall time per stepped tick (between consecutive steps, after the first command)."""
        t = self.t_steps
        n = len(t) - 1
        if n < 1:
            return dict(stepped_ticks=len(t))
        dt = np.diff(np.frombuffer(t, dtype=np.float64))
        wall = t[-1] - t[0]
        return dict(
            stepped_ticks=len(t),
            stepping_wall_s=wall,
            stepping_rtf=n * self.sim.dt / wall if wall > 0 else math.nan,
            tick_wall_median_us=float(np.median(dt) * 1e6),
            tick_wall_p99_us=float(np.percentile(dt, 99) * 1e6),
            tick_wall_max_us=float(dt.max() * 1e6),
        )

    def summary(self) -> str:
        wall = time.monotonic() - self.t_wall0
        s = self.sim
        w = self.tick_wall_stats()
        ticks = (
            f'; per tick {w["tick_wall_median_us"]:.0f} us median, '
            f'{w["tick_wall_p99_us"]:.0f} us p99'
            if 'tick_wall_median_us' in w
            else ''
        )
        return (
            f'{s.tick} ticks, sim {s.t_s:.3f} s in {wall:.2f} s wall '
            f'({s.t_s / wall if wall > 0 else 0.0:.2f}x real time){ticks}; '
            + ', '.join(f'{k} {v}' for k, v in self.stats.items())
        )

    def write_stats(self) -> None:
        """The run's statistics as JSON at stats_path (for scripts/bench_loop.py)."""
        if not self.p.stats_path:
            return
        out = dict(
            mode=self.p.mode,
            command_latency_ticks=self.latency,
            ticks=self.sim.tick,
            sim_time_s=self.sim.t_s,
            wall_s=time.monotonic() - self.t_wall0,
            **self.tick_wall_stats(),
            **self.stats,
        )
        with open(self.p.stats_path, 'w') as f:
            json.dump(out, f, indent=2)


def main(args=None) -> int:
    stop = {'signal': None}

    def on_signal(signum, _frame):
        stop['signal'] = signum

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    rc = 0
    try:
        node = BridgeNode()
        executor = EventsExecutor()
        executor.add_node(node)
        max_t = node.p.max_sim_time_s
        t_report = time.monotonic() + 10.0
        while stop['signal'] is None:
            now = time.monotonic()
            executor.spin_once(timeout_sec=node.timeout_s(now))
            now = time.monotonic()
            node.poll(now)
            if 0.0 <= max_t <= node.sim.t_s:
                node.log.info(f'max_sim_time_s = {max_t} s reached')
                break
            if now >= t_report:
                node.log.info(node.summary())
                t_report = now + 10.0
        if stop['signal'] is not None:
            node.log.info(f'signal {signal.Signals(stop["signal"]).name}: shutting down')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as e:  # bad parameters or model: say what, exit 2
        print(f'{NODE_NAME}: {e}', file=sys.stderr, flush=True)
        rc = 2
    finally:
        if node is not None:
            node.log.info(f'done: {node.summary()}')
            node.write_stats()
            node.sim.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    sys.exit(main())
