"""planner_node: runs the planner core on /cassie/state/low_rate and /downstep/announce and
publishes /planner/reference (thin ROS layer; see GRAPH.md and README.md)."""

from __future__ import annotations

from dataclasses import fields
import math
import signal
import sys

from downstep_common import reference_msg
from downstep_msgs.msg import CassieState, DownstepEvent, PlannerReference
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from downstep_planner import conversions as conv
from downstep_planner.params import PlannerParams
from downstep_planner.planner import Planner

NODE_NAME = 'planner_node'


def qos(depth: int, transient_local: bool = False) -> QoSProfile:
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE
        ),
    )


def declare_params(node: Node, defaults: PlannerParams) -> PlannerParams:
    """Declare every PlannerParams field as a ROS parameter and build the validated params.

    Dynamic typing (an integer in the YAML is accepted for a float); a parameter the planner
    does not know is an error naming the accepted ones.
    """
    names = [f.name for f in fields(PlannerParams)]
    for name in names:
        node.declare_parameter(
            name, getattr(defaults, name), ParameterDescriptor(dynamic_typing=True)
        )
    overrides = set(getattr(node, '_parameter_overrides', {}))
    unknown = sorted(overrides - set(names) - {'use_sim_time'})
    if unknown:
        raise ValueError(f'unknown parameter(s) {unknown}; accepted: {sorted(names)}')
    values = {}
    for name in names:
        v = node.get_parameter(name).value
        d = getattr(defaults, name)
        values[name] = float(v) if isinstance(d, float) and isinstance(v, int) else v
    return PlannerParams.from_dict(values)


class PlannerNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        if not self.has_parameter('use_sim_time') or not self.get_parameter('use_sim_time').value:
            if 'use_sim_time' not in getattr(self, '_parameter_overrides', {}):
                self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
        self.p = declare_params(self, PlannerParams())
        self.planner = Planner(self.p)
        self.log = self.get_logger()
        self.pub = self.create_publisher(PlannerReference, '/planner/reference', qos(10))
        self.create_subscription(CassieState, '/cassie/state/low_rate', self.on_state, qos(10))
        self.create_subscription(
            DownstepEvent, '/downstep/announce', self.on_announce, qos(10, transient_local=True)
        )
        self.n_states = 0
        self.n_published = 0
        self._log_seen = 0
        self._t_last = -math.inf
        self.log.info(
            f'planner up: z_com {self.p.z_com_m} m, T_ssp {self.p.t_ssp_s} s, T_dsp '
            f'{self.p.t_dsp_s} s, vx {self.p.vx_mps} m/s, walking from '
            f'{self.p.t_walk_start_s} s, surfaces '
            f'{"on" if self.planner.surfaces is not None else "off"}'
        )

    def on_state(self, msg: CassieState) -> None:
        obs = conv.obs_from_state(msg)
        if obs.t_s < self._t_last:
            self.log.warn(
                f'sim time went back ({self._t_last:.4f} -> {obs.t_s:.4f} s): state ignored'
            )
            return
        self._t_last = obs.t_s
        self.n_states += 1
        for ref in self.planner.update(obs):
            self.pub.publish(reference_msg.to_msg(ref))
            self.n_published += 1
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
    stop = {'signal': None}

    def on_signal(signum, _frame):
        stop['signal'] = signum

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    rc = 0
    try:
        node = PlannerNode()
        executor = EventsExecutor()
        executor.add_node(node)
        while stop['signal'] is None and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
        if stop['signal'] is not None:
            node.log.info(f'signal {signal.Signals(stop["signal"]).name}: shutting down')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as e:  # bad parameters / surfaces file
        print(f'{NODE_NAME}: {e}', file=sys.stderr, flush=True)
        rc = 2
    finally:
        if node is not None:
            node.log.info(f'done: {node.summary()}')
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    sys.exit(main())
