"""planner_node: runs the planner core on /cassie/state/low_rate and /downstep/announce and
publishes /planner/reference (thin ROS layer; see GRAPH.md and README.md).

Every low-rate state is answered: its references (each with the state's tick and its sequence
number), then /planner/ack (the tick and the count of references published so far), which a
bridge in lockstep with the planner waits for (GRAPH.md, "The lockstep protocol"). A state
of the tick answered last (the bridge re-publishes while it waits) is answered again with the
same ack and does not advance the planner, so the plan depends on the states alone.
"""

from __future__ import annotations

import math
import sys

from downstep_common import reference_msg
from downstep_common.ros import DEFAULT_QOS, LATCHED_QOS, declare_parameters, run_node
from downstep_msgs.msg import CassieState, DownstepEvent, PlannerAck, PlannerReference
from rclpy.node import Node

from downstep_planner import conversions as conv
from downstep_planner.params import PlannerParams
from downstep_planner.planner import Planner


class PlannerNode(Node):
    """Planner behind /cassie/state/low_rate, /downstep/announce -> /planner/reference."""

    NODE_NAME = 'planner_node'

    def __init__(self) -> None:
        super().__init__(self.NODE_NAME)
        self.p = declare_parameters(self, PlannerParams())
        self.planner = Planner(self.p)
        self.log = self.get_logger()
        # transient local: a controller that joins after the first references (the planner
        # answers the bridge's state 0 before the controller is up) still gets them
        self.pub = self.create_publisher(PlannerReference, '/planner/reference', LATCHED_QOS)
        self.pub_ack = self.create_publisher(PlannerAck, '/planner/ack', DEFAULT_QOS)
        self.ack = PlannerAck()
        self.create_subscription(CassieState, '/cassie/state/low_rate', self.on_state, DEFAULT_QOS)
        self.create_subscription(
            DownstepEvent, '/downstep/announce', self.on_announce, LATCHED_QOS
        )
        self.n_states = 0
        self.n_published = 0
        self._log_seen = 0
        self._t_last = -math.inf
        self._tick_last = -1  # tick of the last state answered [-]
        self.log.info(
            f'planner up: z_com {self.p.z_com_m} m, T_ssp {self.p.t_ssp_s} s, T_dsp '
            f'{self.p.t_dsp_s} s, vx {self.p.vx_mps} m/s, walking from '
            f'{self.p.t_walk_start_s} s, surfaces '
            f'{"on" if self.planner.surfaces is not None else "off"}'
        )

    def on_state(self, msg: CassieState) -> None:
        if msg.tick == self._tick_last:  # re-published while the bridge waits: answer again
            self.pub_ack.publish(self.ack)
            return
        obs = conv.obs_from_state(msg)
        if obs.t_s < self._t_last:
            self.log.warn(
                f'sim time went back ({self._t_last:.4f} -> {obs.t_s:.4f} s): state ignored'
            )
            return
        self._t_last = obs.t_s
        self._tick_last = msg.tick
        self.n_states += 1
        for ref in self.planner.update(obs):
            out = reference_msg.to_msg(ref)
            self.n_published += 1
            out.state_tick, out.sequence = msg.tick, self.n_published
            self.pub.publish(out)
        self.ack.header.stamp = msg.header.stamp
        self.ack.header.frame_id = msg.header.frame_id
        self.ack.tick, self.ack.references_published = msg.tick, self.n_published
        self.pub_ack.publish(self.ack)
        self._drain_log()

    def on_announce(self, msg: DownstepEvent) -> None:
        args = conv.announce_args(msg)
        if args is None:
            self.log.warn(
                f'ignored /downstep/announce (kind {msg.kind}, depth {msg.depth}, '
                f'x_start {msg.x_start})'
            )
            return
        self.planner.announce(*args)
        self._drain_log()

    def _drain_log(self) -> None:
        log = self.planner.log
        for t, text in log[self._log_seen :]:
            self.log.info(f'[{t:.3f} s] {text}')
        self._log_seen = len(log)

    def summary(self) -> str:
        return f'{self.n_states} states, {self.n_published} references published'


def main(args=None) -> int:
    return run_node(PlannerNode, args)


if __name__ == '__main__':
    sys.exit(main())
