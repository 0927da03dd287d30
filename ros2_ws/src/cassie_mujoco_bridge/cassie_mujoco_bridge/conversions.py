"""Observation -> ROS messages and ROS messages -> core types, for the bridge node (fast paths).

Messages are allocated once and filled in place every tick; float64[] fields are filled from
numpy through array.array('d', arr.tobytes()) (about 10x faster than from the array itself).
The 2 kHz topics (/clock, /cassie/state, /cassie/torque_command) go through the CDR codec
(downstep_common.cdr) instead.
"""

from __future__ import annotations

import array

from builtin_interfaces.msg import Time
from downstep_common.cdr import STATE_FLAT, STATE_FLAT_QPOS, StateWriter
from downstep_msgs.msg import CassieState, DownstepDecision, DownstepEvent, TerrainState
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .sim import CassieObservation
from .terrain import DownstepRequest, Section, TerrainStatus

WORLD_FRAME = 'world'
PELVIS_FRAME = 'cassie-pelvis'
FOOT_FRAMES = ('left-foot', 'right-foot')


def time_from_ns(t_ns: int) -> Time:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nsec)


def set_stamp(stamp: Time, t_ns: int) -> None:
    """Fill a builtin_interfaces/Time in place from integer nanoseconds."""
    stamp.sec, stamp.nanosec = divmod(t_ns, 1_000_000_000)


def seconds_from_stamp(stamp: Time) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def _point(p, xyz) -> None:
    p.x, p.y, p.z = xyz


def _quat_wxyz(q, wxyz) -> None:
    q.w, q.x, q.y, q.z = wxyz


class MessageFiller:
    """Pre-allocated messages of the bridge, filled from an observation in place."""

    def __init__(self, dt_s: float, joint_names, joint_qpos_adr, joint_dof_adr, joint_actuator):
        self.dt_ns = round(dt_s * 1e9)
        self.state = CassieState()
        self.state.header.frame_id = WORLD_FRAME
        self.clock = Clock()
        self.odom = Odometry()
        self.odom.header.frame_id = WORLD_FRAME
        self.odom.child_frame_id = PELVIS_FRAME  # pose of the pelvis; twist in WORLD axes
        self.joints = JointState()
        self.joints.header.frame_id = ''
        self.joints.name = list(joint_names)
        self._jq = np.asarray(joint_qpos_adr, dtype=int)
        self._jv = np.asarray(joint_dof_adr, dtype=int)
        act = np.asarray(joint_actuator, dtype=int)
        self._j_has_act = act >= 0
        self._j_act = np.where(act >= 0, act, 0)
        self._effort = np.zeros(len(act))
        self.wrenches = (WrenchStamped(), WrenchStamped())
        for w in self.wrenches:
            w.header.frame_id = WORLD_FRAME  # force in world axes, about the foot capsule centre
        self.terrain = TerrainState()
        self.terrain.header.frame_id = WORLD_FRAME
        self.force_peak = Vector3Stamped()
        self.force_peak.header.frame_id = WORLD_FRAME

    def stamp_ns(self, tick: int) -> int:
        return tick * self.dt_ns

    def fill_clock(self, tick: int) -> Clock:
        set_stamp(self.clock.clock, tick * self.dt_ns)
        return self.clock

    def fill_state(
        self, o: CassieObservation, planner_tick: int = -1, planner_references: int = -1
    ) -> CassieState:
        """The CassieState of `o` through rclpy's message (the slow path; the node publishes
        `CdrWriter.state_bytes`), with the planner answer the bridge confirmed."""
        m = self.state
        set_stamp(m.header.stamp, o.tick * self.dt_ns)
        m.tick = o.tick
        m.qpos = array.array('d', o.qpos.tobytes())
        m.qvel = array.array('d', o.qvel.tobytes())
        v = o.flat[:STATE_FLAT_QPOS].tolist()  # layout STATE_FLAT
        pose = m.pelvis_pose
        p, q = pose.position, pose.orientation
        p.x, p.y, p.z = v[0:3]
        q.w, q.x, q.y, q.z = v[3:7]
        tw = m.pelvis_twist
        _point(tw.linear, v[7:10])
        _point(tw.angular, v[10:13])
        _point(m.com_position, v[13:16])
        _point(m.com_velocity, v[16:19])
        _point(m.left_foot_position, v[19:22])
        _point(m.right_foot_position, v[22:25])
        _point(m.left_foot_wrench.force, v[25:28])
        _point(m.left_foot_wrench.torque, v[28:31])
        _point(m.right_foot_wrench.force, v[31:34])
        _point(m.right_foot_wrench.torque, v[34:37])
        m.left_contact, m.right_contact = o.contact
        m.applied_torque = o.applied_torque
        m.mode = o.mode
        _point(m.angular_momentum, v[49:52])
        m.planner_tick, m.planner_references = planner_tick, planner_references
        return m

    def fill_odom(self, o: CassieObservation) -> Odometry:
        """Pelvis pose and twist; the twist in WORLD axes, not the child frame (README)."""
        m = self.odom
        set_stamp(m.header.stamp, o.tick * self.dt_ns)
        v = o.flat[:13].tolist()
        pose = m.pose.pose
        _point(pose.position, v[0:3])
        _quat_wxyz(pose.orientation, v[3:7])
        _point(m.twist.twist.linear, v[7:10])
        _point(m.twist.twist.angular, v[10:13])
        return m

    def fill_joints(self, o: CassieObservation) -> JointState:
        m = self.joints
        set_stamp(m.header.stamp, o.tick * self.dt_ns)
        m.position = array.array('d', o.qpos[self._jq].tobytes())
        m.velocity = array.array('d', o.qvel[self._jv].tobytes())
        np.multiply(o.applied_torque[self._j_act], self._j_has_act, out=self._effort)
        m.effort = array.array('d', self._effort.tobytes())
        return m

    def fill_wrenches(self, o: CassieObservation) -> tuple[WrenchStamped, WrenchStamped]:
        w = o.flat[STATE_FLAT['wrench']].tolist()
        for i, m in enumerate(self.wrenches):
            set_stamp(m.header.stamp, o.tick * self.dt_ns)
            _point(m.wrench.force, w[6 * i : 6 * i + 3])
            _point(m.wrench.torque, w[6 * i + 3 : 6 * i + 6])
        return self.wrenches

    def fill_force_peak(self, tick: int, peak_fz) -> Vector3Stamped:
        """/cassie/foot_force_peak: x, y = the largest vertical ground force on the left, right
        foot over the ticks since the previous message, up to and including `tick` [N]; z = 0."""
        m = self.force_peak
        set_stamp(m.header.stamp, tick * self.dt_ns)
        m.vector.x, m.vector.y = float(peak_fz[0]), float(peak_fz[1])
        m.vector.z = 0.0
        return m

    def fill_terrain(self, s: TerrainStatus, tick: int) -> TerrainState:
        m = self.terrain
        set_stamp(m.header.stamp, tick * self.dt_ns)
        m.active = s.active
        m.kind = s.kind
        m.depth = s.depth_m
        m.current_depth = s.current_depth_m
        m.x_start = s.x_start_m
        m.x_end = s.x_end_m
        m.drop_time = s.drop_time_s
        return m


class CdrWriter(StateWriter):
    """The codec's StateWriter (downstep_common.cdr) fed from the simulator's observation."""

    def state_bytes(
        self, o: CassieObservation, planner_tick: int = -1, planner_references: int = -1
    ) -> bytes:
        """The CassieState of `o`, carrying the planner answer the bridge confirmed (-1, -1:
        not gated)."""
        return self.pack(o.tick, o.flat, o.contact, o.mode, planner_tick, planner_references)


def announce_event(section: Section, t_ns: int) -> DownstepEvent:
    """The /downstep/announce message of a placed section (placement resolved)."""
    m = DownstepEvent()
    m.header.frame_id = WORLD_FRAME
    set_stamp(m.header.stamp, t_ns)
    m.kind = int(section.kind)
    m.depth = section.depth_m
    m.length = section.x_end_m - section.x_start_m  # inf for a curb
    m.x_start = section.x_start_m
    return m


def request_from_event(msg: DownstepEvent) -> DownstepRequest:
    return DownstepRequest(
        kind=int(msg.kind),
        depth_m=float(msg.depth),
        length_m=float(msg.length),
        x_start_m=float(msg.x_start),
    )


def decision_message(
    event: DownstepEvent, accepted: bool, reason: str, counts: tuple[int, int], t_ns: int
) -> DownstepDecision:
    """The /downstep/decision message of one received event: `counts` = (accepted, rejected)
    so far, this event included."""
    m = DownstepDecision()
    m.header.frame_id = WORLD_FRAME
    set_stamp(m.header.stamp, t_ns)
    m.accepted_count, m.rejected_count = counts
    m.sequence = m.accepted_count + m.rejected_count
    m.accepted = bool(accepted)
    m.reason = reason
    m.event = event
    return m
