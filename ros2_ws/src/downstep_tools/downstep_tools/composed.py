"""Composed mode: bridge, planner and controller nodes in ONE process, one EventsExecutor.

What ROS 2 composition does for C++ components: the nodes keep their classes, topics, QoS and
parameters (each from its own config file), but share one process and one executor, so a 2 kHz
round trip bridge -> controller -> bridge takes about 34 us instead of about 150 us between
processes. The loop is the bridge's own (spin_once with the bridge's timeout, then its poll:
discovery, watchdog, realtime stepping). The recorder stays a separate process
(scripts/record_bag.py): on two cores it writes the bag on the other one.

Parameters: each node reads the same file as in its own process (bridge.yaml, planner.yaml,
controller.yaml), merged into one params file with a section per node name;
`-p NODE:NAME:=VALUE` overrides one, e.g.
    scripts/run_composed.py -p bridge_node:command_latency_ticks:=1 -p planner_node:vx_mps:=0.6
Needs `source scripts/env.sh`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import signal
import sys
import tempfile
import time

import yaml

from downstep_tools import graph

NODES = tuple(graph.NODES)


def parse_value(text: str):
    """A -p value as a ROS YAML value ('true' -> True, '0.6' -> 0.6, 'abc' -> 'abc')."""
    value = yaml.safe_load(text) if text != '' else ''
    return value


def parse_override(text: str) -> tuple[str, str, object]:
    """NODE:NAME:=VALUE -> (node, name, value)."""
    head, sep, value = text.partition(':=')
    node, sep2, name = head.partition(':')
    if not sep or not sep2 or node not in NODES or not name:
        raise argparse.ArgumentTypeError(
            f'-p wants NODE:NAME:=VALUE with NODE one of {NODES}, got {text!r}'
        )
    return node, name, parse_value(value)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog='scripts/run_composed.py',
        description='Run bridge_node, planner_node and controller_node in one process with one '
        "EventsExecutor (composed mode). Exit 0 on SIGINT/SIGTERM or at the bridge's "
        'max_sim_time_s, 2 on bad parameters.',
    )
    p.add_argument(
        '-p',
        '--param',
        dest='params',
        action='append',
        default=[],
        type=parse_override,
        metavar='NODE:NAME:=VALUE',
        help=f'override a parameter of one node ({", ".join(NODES)}); repeatable',
    )
    p.add_argument(
        '--bridge-params',
        type=Path,
        default=None,
        help='bridge params file (default: the installed config/bridge.yaml)',
    )
    p.add_argument(
        '--planner-params',
        type=Path,
        default=None,
        help='planner params file (default: the installed config/planner.yaml)',
    )
    p.add_argument(
        '--controller-params',
        type=Path,
        default=None,
        help='ControllerParams YAML (default: the installed config/controller.yaml)',
    )
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        doc = graph.composed_params(
            args.params,
            {
                'bridge_node': args.bridge_params,
                'planner_node': args.planner_params,
                'controller_node': args.controller_params,
            },
        )
    except (OSError, ValueError) as e:
        print(f'run_composed: {e}', file=sys.stderr, flush=True)
        return 2

    from cassie_mujoco_bridge.bridge_node import BridgeNode
    from downstep_controller.controller_node import ControllerNode
    from downstep_planner.planner_node import PlannerNode
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = {'signal': None}

    def on_signal(signum, _frame):
        stop['signal'] = signum

    with tempfile.NamedTemporaryFile(
        'w', suffix='.yaml', prefix='composed-params-', delete=False
    ) as f:
        yaml.safe_dump(doc, f)
        params_file = f.name
    rclpy.init(
        args=['run_composed', '--ros-args', '--params-file', params_file],
        signal_handler_options=SignalHandlerOptions.NO,
    )
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    nodes = []
    rc = 0
    bridge = None
    try:
        # Subscribers first, so the bridge's first states find them.
        nodes.append(PlannerNode())
        nodes.append(ControllerNode())
        bridge = BridgeNode()
        nodes.append(bridge)
        executor = EventsExecutor()
        for n in nodes:
            executor.add_node(n)
        log = bridge.get_logger()
        log.info(
            f'composed: {", ".join(n.get_name() for n in nodes)} in one process '
            f'(params {params_file})'
        )
        max_t = bridge.p.max_sim_time_s
        t_report = time.monotonic() + 10.0
        while stop['signal'] is None:
            now = time.monotonic()
            executor.spin_once(timeout_sec=bridge.timeout_s(now))
            now = time.monotonic()
            bridge.poll(now)
            if 0.0 <= max_t <= bridge.sim.t_s:
                log.info(f'max_sim_time_s = {max_t} s reached')
                break
            if now >= t_report:
                for n in nodes:
                    n.get_logger().info(n.summary())
                t_report = now + 10.0
        if stop['signal'] is not None:
            log.info(f'signal {signal.Signals(stop["signal"]).name}: shutting down')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as e:  # bad parameters or model: say what, exit 2
        print(f'run_composed: {e}', file=sys.stderr, flush=True)
        rc = 2
    finally:
        for n in reversed(nodes):
            n.get_logger().info(f'done: {n.summary()}')
        if bridge is not None:
            bridge.write_stats()
            bridge.sim.close()
        for n in reversed(nodes):
            n.destroy_node()
        rclpy.try_shutdown()
        Path(params_file).unlink(missing_ok=True)
    return rc


if __name__ == '__main__':
    sys.exit(main())
