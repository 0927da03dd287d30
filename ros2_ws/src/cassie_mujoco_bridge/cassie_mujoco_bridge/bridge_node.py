"""bridge_node: CassieSim at 2 kHz behind the topics of GRAPH.md (wiring only).

/clock and /cassie/state every tick (CDR bytes), the low-rate state and the ground-truth topics
at their rates, the terrain and the downstep events, and the command channel of this run
(/cassie/command_channel, latched: a token drawn at start and the topic it names); the torque
commands (bytes) come in on that topic only, and /cassie/release, /downstep/inject, (with
wait_for_planner) /planner/ack and (with wait_for_recorder, the start gate) /recorder/ready
come in. The bridge reads no other command topic: a publisher on /cassie/torque_command or on
another run's channel is named from the ROS graph once a second (`unpaired_publishers`; none of
its messages reaches this process). Every /downstep/inject event is answered on
/downstep/decision and in the log, accepted or rejected (`events_accepted`, `events_rejected`).
When to step (lockstep strict or pipelined, with or without the planner, realtime, watchdog,
which commands count) is decided by `scheduler.Scheduler`; realtime's deadline books are
`deadlines.DeadlineBook`.
"""

from __future__ import annotations

from collections import ChainMap
import sys
import time

from cassie_description.urdf import urdf_from_model
from downstep_common import cdr, command_channel, ros
from downstep_msgs.msg import (
    CassieState,
    CommandChannel,
    DownstepDecision,
    DownstepEvent,
    PlannerAck,
    TerrainState,
    TorqueCommand,
)
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from . import conversions as conv
from . import visualization as viz
from .frames import BodyFrames
from .params import BridgeParams
from .peaks import WindowPeak
from .run_stats import RunStats
from .scheduler import Scheduler
from .sim import CassieSim
from .terrain import Kind

UNPAIRED_CHECK_PERIOD_S = 1.0  # look for command publishers off the channel this often [s wall]
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'  # rmw's node name of an endpoint not matched to a node yet
VIEW_QOS = ros.qos(100)  # /tf (tf2's dynamic broadcaster profile)
LATCHED_ONE_QOS = ros.qos(1, transient_local=True)  # /tf_static, /robot_description
RECORDER_READY_TOPIC = '/recorder/ready'  # the start gate (wait_for_recorder)


class BridgeNode(Node):
    """CassieSim behind the topics of GRAPH.md."""

    NODE_NAME = 'bridge_node'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.p = p = ros.declare_parameters(self, BridgeParams())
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
        self.pub_clock = pub(Clock, '/clock', ros.SINGLE_QOS)
        lockstep = ros.lockstep_qos(p.command_latency_ticks)
        self.pub_state = pub(CassieState, '/cassie/state', lockstep)
        self.pub_low = pub(CassieState, '/cassie/state/low_rate', ros.DEFAULT_QOS)
        self.pub_force_peak = pub(Vector3Stamped, '/cassie/foot_force_peak', ros.DEFAULT_QOS)
        self.force_peak = WindowPeak(2)  # vertical foot forces since the last low-rate state
        self.pub_odom = pub(Odometry, '/cassie/odom', ros.DEFAULT_QOS)
        self.pub_joints = pub(JointState, '/cassie/joint_states', ros.DEFAULT_QOS)
        self.pub_wrench = tuple(
            pub(WrenchStamped, f'/cassie/foot_wrench/{side}', ros.DEFAULT_QOS)
            for side in ('left', 'right')
        )
        self.pub_announce = pub(DownstepEvent, '/downstep/announce', ros.LATCHED_QOS)
        self.pub_terrain = pub(TerrainState, '/downstep/terrain', ros.DEFAULT_QOS)
        self.pub_decision = pub(DownstepDecision, '/downstep/decision', ros.DECISIONS_QOS)
        # the command channel of this run: its own topic, so only the controller that read the
        # channel reaches the bridge (cassie_mujoco_bridge README, "Whose commands count")
        self.token = command_channel.new_token()
        self.command_topic = command_channel.topic_of(self.token)
        self.pub_channel = pub(CommandChannel, command_channel.CHANNEL_TOPIC, ros.LATCHED_QOS)
        self.pub_channel.publish(CommandChannel(token=self.token, topic=self.command_topic))
        # for viewers: the body frames (/tf at the ground-truth rate), the URDF and the terrain
        self.frames = BodyFrames(sim.model)
        self.tf = viz.TfWriter(self.frames.dynamic_names)
        self.pub_tf = pub(TFMessage, '/tf', VIEW_QOS)
        self.pub_tf_static = pub(TFMessage, '/tf_static', LATCHED_ONE_QOS)
        f = self.frames
        self.pub_tf_static.publish(
            viz.TfWriter(f.static_names).pack(0, f.static_pos, f.static_quat_wxyz)
        )
        self.pub_description = pub(String, '/robot_description', LATCHED_ONE_QOS)
        self.pub_description.publish(String(data=urdf_from_model(sim.model)))
        self.pub_terrain_marker = pub(MarkerArray, '/downstep/terrain_marker', ros.DEFAULT_QOS)
        self.terrain_markers = viz.TerrainMarkers()
        self.create_subscription(
            TorqueCommand, self.command_topic, self.on_command, lockstep, raw=True
        )
        self.unpaired: set[tuple] = set()  # publishers named off the channel: (topic, gid)
        self.unnamed: set[tuple] = set()  # seen once before their node's name was known
        self.t_graph_check = 0.0  # wall time of the next look for them [s]
        self.log.info(
            f'commands are taken from {self.command_topic} only (announced on '
            f'{command_channel.CHANNEL_TOPIC}); {command_channel.UNPAIRED_TOPIC} is not read'
        )
        if self.sched.wait_planner:
            self.create_subscription(
                PlannerAck, '/planner/ack', self.on_planner_ack, ros.DEFAULT_QOS
            )
        elif p.wait_for_planner:
            self.log.info('wait_for_planner is unused in realtime mode (free-running)')
        self.create_subscription(Empty, '/cassie/release', self.on_release, ros.SINGLE_QOS)
        self.create_subscription(DownstepEvent, '/downstep/inject', self.on_inject, ros.EVENTS_QOS)
        self.counts = dict(unpaired_publishers=0, events_accepted=0, events_rejected=0)
        self.stats = RunStats(
            p.stats_path,
            p.mode,
            self.sched.latency,
            ChainMap(self.sched.stats, self.counts),
            self.sched.deadlines,
            self.sched.wait_planner,
        )
        # start gate: no command is taken before the recorder receives the states
        self.recorder_ready = not p.wait_for_recorder
        self.gated_command: bytes | None = None  # the latest command that came before it
        if p.wait_for_recorder:
            self.create_subscription(
                Empty, RECORDER_READY_TOPIC, self.on_recorder_ready, ros.LATCHED_QOS
            )
            self.log.info(f'wait_for_recorder: stepping once {RECORDER_READY_TOPIC} arrives')
        self.safe_hold = False  # the pelvis hold of the watchdog's safe mode is on
        self.terrain_version = -1
        self.mj_warnings: dict[str, int] = {}
        if not p.wait_for_recorder:
            self.publish_tick()  # gated: once a subscriber listens (poll), see `listened`

    def step(self, n: int = 1) -> None:
        """Step n ticks, each with the scheduler's torque for it: release when due, step,
        handle terrain changes, publish."""
        sim, sched = self.sim, self.sched
        for _ in range(n):
            if sim.held and not self.safe_hold and 0.0 <= self.p.release_after_s <= sim.t_s:
                sim.release()
                self.log.info(f'pelvis released at t = {sim.t_s:.4f} s (release_after_s)')
            sched.before_step(sim.tick, time.monotonic())
            sim.step(sched.torque)
            self.stats.steps.mark()
            for ch in sim.pop_terrain_changes():
                self.on_terrain_change(ch)
            self.publish_tick()

    def publish_tick(self) -> None:
        sim, fill, k = self.sim, self.fill, self.sim.tick
        obs = sim.observation()
        self.pub_clock.publish(self.cdr.clock_bytes(k))
        state = self.cdr.state_bytes(obs, self.sched.planner_tick, self.sched.planner_references)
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
            self.pub_tf.publish(self.tf.pack(fill.stamp_ns(k), *self.frames.dynamic(sim.data)))
        if k % self.n_terrain == 0:
            self.check_warnings()
        if k % self.n_terrain == 0 or sim.terrain.geometry_version != self.terrain_version:
            self.terrain_version = sim.terrain.geometry_version
            self.pub_terrain.publish(fill.fill_terrain(sim.terrain.status(), k))
            self.pub_terrain_marker.publish(self.terrain_markers.bytes_of(fill.terrain))
        self.sched.published(time.monotonic())

    def check_warnings(self) -> None:
        w = self.sim.warnings()
        if w != self.mj_warnings:
            self.log.error(
                f'MuJoCo warnings at t = {self.sim.t_s:.4f} s: {w} (a diverged '
                'state is reset by MuJoCo: the run is no longer meaningful)'
            )
            self.mj_warnings = w

    def on_recorder_ready(self, _msg: Empty) -> None:
        """The start gate opens: the recorder receives the states; the command that came
        meanwhile (if any) steps now."""
        if self.recorder_ready:
            return
        self.recorder_ready = True
        self.log.info(f'recorder ready ({RECORDER_READY_TOPIC}) at tick {self.sim.tick}')
        raw, self.gated_command = self.gated_command, None
        if raw is not None:
            self.on_command(raw)

    def listened(self) -> bool:
        """The start gate publishes the pre-start states only once /clock and /cassie/state
        have a subscriber (the run's recorder subscribes before the bridge starts), so that
        none of them is published into the void and missing from the bag's head."""
        return bool(
            self.pub_clock.get_subscription_count() and self.pub_state.get_subscription_count()
        )

    def on_command(self, raw: bytes) -> None:
        if not self.recorder_ready:
            self.gated_command = raw  # the start gate: taken when the recorder is ready
            return
        sim = self.sim
        tick, tau, why = cdr.decode_command_checked(raw)
        d = self.sched.on_command(tick, tau, time.monotonic(), sim.tick)
        if d.bad:
            self.log.warn(f'command for tick {tick} ignored: {why}', throttle_duration_sec=1.0)
        if d.left_damping:
            sim.set_damping(False)
            if self.safe_hold:
                self.safe_hold = False
                sim.release()
            self.log.info(
                f'fresh command for tick {tick} at t = {sim.t_s:.4f} s: leaving damping mode'
                ' (pelvis released)'
            )
        if d.first:
            self.log.info(f'first command (tick {tick}); stepping')
        self.step(d.steps)

    def check_unpaired_publishers(self) -> None:
        """Name every TorqueCommand publisher off this run's channel (on /cassie/torque_command
        or another run's channel topic), once each, from the ROS graph: the bridge subscribes
        to none of those topics, so their messages never reach it, whatever their rate (the
        README, "Whose commands count"). A publisher is one endpoint (its GID); one seen
        before its node's name is known is named at the next look (or unnamed then). More than
        one publisher on the channel is an error."""
        prefix = command_channel.UNPAIRED_TOPIC
        for topic, _types in self.get_topic_names_and_types():
            if topic != prefix and not topic.startswith(prefix + '/'):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if topic == self.command_topic:
                if len(infos) > 1:
                    self.log.error(
                        f'{len(infos)} publishers on the command channel {topic}: '
                        + ', '.join(
                            f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos
                        ),
                        throttle_duration_sec=10.0,
                    )
                continue
            for info in infos:
                key = (topic, bytes(info.endpoint_gid))
                if key in self.unpaired:
                    continue
                if info.node_name == UNKNOWN_NODE and key not in self.unnamed:
                    self.unnamed.add(key)
                    continue
                self.unpaired.add(key)
                self.counts['unpaired_publishers'] = len(self.unpaired)
                who = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                self.log.warn(
                    f'commands of {who} on {topic} ignored: this run takes commands from '
                    f'{self.command_topic} only'
                )

    def on_planner_ack(self, msg: PlannerAck) -> None:
        steps = self.sched.on_planner_answer(
            msg.tick, msg.references_published, time.monotonic(), self.sim.tick
        )
        self.step(steps)

    def on_release(self, _msg: Empty) -> None:
        if self.sim.held:
            self.sim.release()
            self.log.info(f'pelvis released at t = {self.sim.t_s:.4f} s (/cassie/release)')

    def on_inject(self, msg: DownstepEvent) -> None:
        """Accept or reject the event, and say which in the log and on /downstep/decision
        (whatever it holds: an event that cannot be evaluated is rejected)."""
        try:
            req = conv.request_from_event(msg)
            what = req.describe()
            d = self.sim.inject(req)
            accepted, reason, section = d.accepted, d.reason, d.section
        except Exception as e:  # an event never ends the run, nor goes unanswered
            what = f'downstep kind={msg.kind!r} depth={msg.depth!r}'
            accepted, section = False, None
            reason = f'cannot be evaluated ({type(e).__name__}: {e})'
        c = self.counts
        c['events_accepted' if accepted else 'events_rejected'] += 1
        n = (c['events_accepted'], c['events_rejected'])
        if accepted:
            self.log.info(f'event {sum(n)}: {what} accepted: {reason}')
        else:
            self.log.warn(f'event {sum(n)}: {what} REJECTED: {reason}')
        t_ns = self.fill.stamp_ns(self.sim.tick)
        self.pub_decision.publish(conv.decision_message(msg, accepted, reason, n, t_ns))
        if section is not None:
            self.after_placement(section)

    def on_terrain_change(self, ch) -> None:
        warn, text = ch.describe()
        (self.log.warn if warn else self.log.info)(text)
        if ch.what == 'placed':
            self.after_placement(ch.section)

    def after_placement(self, section) -> None:
        sim, fill = self.sim, self.fill
        if section.kind is Kind.PLANNED:
            self.pub_announce.publish(conv.announce_event(section, fill.stamp_ns(sim.tick)))
        self.pub_terrain.publish(fill.fill_terrain(sim.terrain.status(), sim.tick))
        self.pub_terrain_marker.publish(self.terrain_markers.bytes_of(fill.terrain))
        self.terrain_version = sim.terrain.geometry_version

    def poll(self, now: float) -> None:
        """Discovery re-publication, watchdog, and wall-clock stepping (realtime, damping);
        once a second, the command publishers off the channel."""
        if now >= self.t_graph_check:
            self.t_graph_check = now + UNPAIRED_CHECK_PERIOD_S
            self.check_unpaired_publishers()
        d = self.sched.poll(now, self.sim.tick)
        if d.republish:
            if self.recorder_ready or self.listened():
                self.publish_tick()  # discovery: state k again until the first command (answer)
            else:
                self.sched.published(now)  # gated, no subscriber yet: look again in a period
        if d.silent_peer is not None:
            sim = self.sim
            self.safe_hold = self.safe_hold or not sim.held
            sim.set_damping(True)
            sim.hold_here()
            self.log.error(
                f'watchdog: {d.silent_peer} silent for {d.watchdog_s:.2f} s at tick '
                f'{sim.tick} (t = {sim.t_s:.4f} s; limit {self.sched.watchdog_s} s): '
                'damping mode, pelvis held where it is, until it answers again'
            )
            hung = self.sched.hung_peer
            if 'detected_unix_s' not in hung:
                hung['detected_unix_s'] = time.time()
            self.write_stats()  # the run's monitor reads hung_peer from the file now

        self.step(d.steps)

    def timeout_s(self, now: float) -> float:
        """How long spin_once may block before poll() has work."""
        return self.sched.timeout_s(now)

    spin_timeout_s = timeout_s  # the runner's name

    def after_spin(self, now: float) -> bool:
        self.poll(now)
        if self.sched.stop_due(self.sim.tick):
            self.log.info(f'max_sim_time_s = {self.p.max_sim_time_s} s reached')
            return False
        return True

    def summary(self) -> str:
        return self.stats.summary(self.sim.tick, self.sim.t_s, self.sim.dt)

    periodic_summary = summary

    def write_stats(self) -> None:
        """The run's statistics as JSON at stats_path (scripts/bench_loop.py, the run's
        monitor and summary)."""
        self.stats.write(
            self.sim.tick,
            self.sim.t_s,
            self.sim.dt,
            hung_peer=self.sched.hung_peer,
            command_channel=self.command_topic,
            longest_wait_s=self.sched.longest_wait_s,
        )

    def shutdown(self) -> None:
        self.check_unpaired_publishers()  # the last look, for the statistics
        self.write_stats()
        self.sim.close()


def main(args=None) -> int:
    return ros.run_node(BridgeNode, args)


if __name__ == '__main__':
    sys.exit(main())
