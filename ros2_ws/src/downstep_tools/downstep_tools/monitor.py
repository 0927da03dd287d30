"""The run script's own node: follows sim time, injects the downstep event, ends the run.

It follows sim time on /cassie/odom, injects the downstep event at its time, and ends the run at
the end time, on a fall, on a stall or when a process dies. A hung node is a stall with a name:
the bridge's watchdog names the peer that went silent (the controller, or the planner it waits
for) in its statistics file at once (`hung_peer`), which the monitor reads every spin.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import time

from downstep_msgs.msg import DownstepEvent
from nav_msgs.msg import Odometry
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from downstep_tools.gait import FALL_HEIGHT_M

FALL_CONFIRM_S = 0.5  # sim seconds after a fall before the run is ended [s]


class RunMonitor:
    """Drives one run; `run()` returns 'done', 'fell', 'interrupted', 'stalled' or 'died'."""

    def __init__(self, event: dict | None, t_end_s: float, bridge_stats: Path | None = None):
        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node('run_monitor', context=self._context)
        self._executor = EventsExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._event = event
        self._event_sent = event is None
        self._t_end_s = t_end_s
        self.t_sim_s = -1.0
        self.t_fall_s = math.nan
        self._last_progress_wall = time.monotonic()
        self._bridge_stats = bridge_stats
        self._stats_mtime = time.time_ns()  # a file older than the run is not its own
        self.hung: dict | None = None  # the bridge's hung_peer: node, tick, silent_s, ...
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self._inject = self._node.create_publisher(DownstepEvent, '/downstep/inject', qos)
        self._node.create_subscription(Odometry, '/cassie/odom', self._on_odom, qos)

    def _on_odom(self, msg: Odometry) -> None:
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if t > self.t_sim_s:
            self._last_progress_wall = time.monotonic()
        self.t_sim_s = t
        if msg.pose.pose.position.z < FALL_HEIGHT_M and math.isnan(self.t_fall_s):
            self.t_fall_s = t

    def _send_event(self) -> None:
        ev = self._event
        msg = DownstepEvent()
        msg.kind = (
            DownstepEvent.KIND_PLANNED if ev['kind'] == 'planned' else DownstepEvent.KIND_UNPLANNED
        )
        msg.depth = float(ev['depth'])
        msg.length = float(ev['length'])
        msg.x_start = math.nan
        msg.header.stamp.sec = int(self.t_sim_s)
        msg.header.stamp.nanosec = int((self.t_sim_s % 1.0) * 1e9)
        self._inject.publish(msg)
        self._event_sent = True
        self._node.get_logger().info(
            f'injected {ev["kind"]} downstep of {ev["depth"]:.3f} m at t = {self.t_sim_s:.3f} s'
        )

    @property
    def hung_node(self) -> str | None:
        """The node the bridge found silent ('controller', 'planner'), else None."""
        return self.hung['node'] if self.hung else None

    def _read_hung(self) -> dict | None:
        """The bridge's hung_peer, from its statistics file when that changed."""
        try:
            mtime = os.stat(self._bridge_stats).st_mtime_ns
        except (OSError, TypeError):
            return None
        if mtime <= self._stats_mtime:
            return None
        self._stats_mtime = mtime
        try:
            return json.loads(Path(self._bridge_stats).read_text()).get('hung_peer')
        except (OSError, ValueError):
            return None

    def run(self, stop, dead, stall_timeout_s: float) -> str:
        while True:
            self._executor.spin_once(timeout_sec=0.05)
            if stop():
                return 'interrupted'
            if dead():
                return 'died'
            self.hung = self.hung or self._read_hung()
            if self.hung:
                return 'stalled'
            if not self._event_sent and self.t_sim_s >= self._event['at']:
                self._send_event()
            if self.t_sim_s >= self._t_end_s:
                return 'done'
            if not math.isnan(self.t_fall_s) and self.t_sim_s > self.t_fall_s + FALL_CONFIRM_S:
                return 'fell'
            if time.monotonic() - self._last_progress_wall > stall_timeout_s:
                return 'stalled'

    def close(self) -> None:
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)
