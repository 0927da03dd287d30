"""Synthetic graph traffic for recorder tests and benchmarks: numbered messages at a tick rate.

Per tick (default 2 kHz): /clock, /cassie/state, /cassie/torque_command, /controller/status
(best effort); every 10 ticks /cassie/state/low_rate; every 200 ticks /downstep/terrain and
/planner/reference; /downstep/announce (transient_local) 3 times. Every message carries its
tick in `tick`, `step_index` or the stamp (sim time = tick / rate), so a reader can check
counts and order. Waits for a subscriber on each topic first; prints a JSON report at the end.
"""

import argparse
import array
import json
import sys
import time

from builtin_interfaces.msg import Time
from downstep_msgs.msg import (
    CassieState,
    ControllerStatus,
    DownstepEvent,
    PlannerReference,
    TerrainState,
    TorqueCommand,
)
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock

NQ, NV = 35, 32  # Cassie with a floating base (sizes only; the values are synthetic)


def stamp_of(tick: int, rate_hz: float) -> Time:
    t_ns = round(tick * 1e9 / rate_hz)
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def qos(depth: int, reliable: bool = True, transient_local: bool = False) -> QoSProfile:
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE
        ),
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--rate', type=float, default=2000.0, help='ticks per second [Hz]')
    parser.add_argument('--ticks', type=int, default=4000, help='number of ticks')
    parser.add_argument(
        '--depth',
        type=int,
        default=1,
        help='history depth of the per-tick reliable publishers (graph: 1)',
    )
    parser.add_argument(
        '--wait-timeout',
        type=float,
        default=20.0,
        help='seconds to wait for a subscriber on every topic',
    )
    parser.add_argument(
        '--max-catch-up',
        type=float,
        default=0.01,
        metavar='S',
        help='when further behind schedule than this, shift the schedule '
        'instead of bursting (default 0.01 s = 20 ticks at 2 kHz)',
    )
    parser.add_argument(
        '--settle',
        type=float,
        default=0.0,
        help='seconds to wait after every topic matched, before publishing',
    )
    parser.add_argument('--report', default=None, help='write the JSON report here too')
    args = parser.parse_args()

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('graph_publisher')
    pubs = {
        '/clock': node.create_publisher(Clock, '/clock', qos(args.depth)),
        '/cassie/state': node.create_publisher(CassieState, '/cassie/state', qos(args.depth)),
        '/cassie/torque_command': node.create_publisher(
            TorqueCommand, '/cassie/torque_command', qos(args.depth)
        ),
        '/controller/status': node.create_publisher(
            ControllerStatus, '/controller/status', qos(10, reliable=False)
        ),
        '/cassie/state/low_rate': node.create_publisher(
            CassieState, '/cassie/state/low_rate', qos(10)
        ),
        '/downstep/terrain': node.create_publisher(TerrainState, '/downstep/terrain', qos(10)),
        '/planner/reference': node.create_publisher(
            PlannerReference, '/planner/reference', qos(10)
        ),
        '/downstep/announce': node.create_publisher(
            DownstepEvent, '/downstep/announce', qos(10, transient_local=True)
        ),
    }
    t0 = time.monotonic()
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() - t0 > args.wait_timeout:
            missing = [t for t, p in pubs.items() if p.get_subscription_count() == 0]
            print(
                f'graph_publisher: no subscriber on {missing} after {args.wait_timeout} s',
                file=sys.stderr,
                flush=True,
            )
            return 3
        time.sleep(0.01)
    t_matched = time.monotonic() - t0
    time.sleep(args.settle)
    print(
        f'graph_publisher: matched after {t_matched:.3f} s; publishing',
        file=sys.stderr,
        flush=True,
    )

    state = CassieState()
    state.header.frame_id = 'world'
    state.qpos = array.array('d', [0.1 * i for i in range(NQ)])
    state.qvel = array.array('d', [0.01 * i for i in range(NV)])
    state.applied_torque = [float(i) for i in range(10)]
    state.mode = CassieState.MODE_RUNNING
    command = TorqueCommand()
    command.torque = [0.5 * i for i in range(10)]
    status = ControllerStatus()
    status.qp_status = 1
    clock = Clock()
    low_rate = CassieState()
    low_rate.qpos = array.array('d', [0.2] * NQ)
    low_rate.qvel = array.array('d', [0.3] * NV)
    terrain = TerrainState()
    reference = PlannerReference()
    reference.knot_tau = array.array('d', [0.0, 0.1, 0.2, 0.3])
    event = DownstepEvent()
    event.depth = 0.1

    sent = {topic: 0 for topic in pubs}
    keys = {topic: [] for topic in pubs}  # the stamp [ns] of every message sent, in order
    period = 1.0 / args.rate
    late_ticks = 0
    max_late_s, max_late_tick = 0.0, None
    max_tick_s, max_tick_at = 0.0, None
    resyncs, t_lost_s = 0, 0.0
    t_start = time.perf_counter()
    t_begin = t_start
    for tick in range(args.ticks):
        target = t_start + tick * period
        now = time.perf_counter()
        if target > now:
            time.sleep(target - now)  # no busy wait: the machine is shared
        elif now - target > 2 * period:
            late_ticks += 1  # behind schedule: catch up at once, up to --max-catch-up
            if now - target > max_late_s:
                max_late_s, max_late_tick = now - target, tick
            if now - target > args.max_catch_up:
                # A stalled process (the machine is shared) must not answer with a burst
                # of hundreds of ticks: a lockstep bridge never does. Shift the schedule.
                t_start += now - target
                t_lost_s += now - target
                resyncs += 1
        t_tick = time.perf_counter()
        stamp = stamp_of(tick, args.rate)
        key = stamp.sec * 1_000_000_000 + stamp.nanosec
        clock.clock = stamp
        pubs['/clock'].publish(clock)
        state.header.stamp = stamp
        state.tick = tick
        pubs['/cassie/state'].publish(state)
        command.header.stamp = stamp
        command.tick = tick
        pubs['/cassie/torque_command'].publish(command)
        status.header.stamp = stamp
        status.tick = tick
        pubs['/controller/status'].publish(status)
        sent['/clock'] += 1
        keys['/clock'].append(key)
        sent['/cassie/state'] += 1
        keys['/cassie/state'].append(key)
        sent['/cassie/torque_command'] += 1
        keys['/cassie/torque_command'].append(key)
        sent['/controller/status'] += 1
        keys['/controller/status'].append(key)
        if tick % 10 == 0:
            low_rate.header.stamp = stamp
            low_rate.tick = tick
            pubs['/cassie/state/low_rate'].publish(low_rate)
            sent['/cassie/state/low_rate'] += 1
            keys['/cassie/state/low_rate'].append(key)
        if tick % 200 == 0:
            terrain.header.stamp = stamp
            pubs['/downstep/terrain'].publish(terrain)
            reference.header.stamp = stamp
            reference.step_index = tick // 200
            pubs['/planner/reference'].publish(reference)
            sent['/downstep/terrain'] += 1
            keys['/downstep/terrain'].append(key)
            sent['/planner/reference'] += 1
            keys['/planner/reference'].append(key)
        if tick in (0, args.ticks // 2, args.ticks - 1):
            event.header.stamp = stamp
            pubs['/downstep/announce'].publish(event)
            sent['/downstep/announce'] += 1
            keys['/downstep/announce'].append(key)
        if time.perf_counter() - t_tick > max_tick_s:
            max_tick_s, max_tick_at = time.perf_counter() - t_tick, tick
    t_publish = time.perf_counter() - t_begin
    unacked = [
        t
        for t, p in pubs.items()
        if t != '/controller/status'
        and not p.wait_for_all_acked(rclpy.duration.Duration(seconds=10.0))
    ]
    time.sleep(0.2)  # best effort: give the last samples time to be taken
    report = {
        'sent': sent,
        'keys': keys,
        'rate_hz': args.rate,
        'ticks': args.ticks,
        'publish_wall_s': round(t_publish, 4),
        'achieved_rate_hz': round(args.ticks / t_publish, 1),
        'late_ticks': late_ticks,
        'resyncs': resyncs,
        'resync_s': round(t_lost_s, 4),
        'max_late_s': round(max_late_s, 4),
        'max_late_tick': max_late_tick,
        'max_publish_tick_s': round(max_tick_s, 4),
        'max_publish_tick_at': max_tick_at,
        'match_wait_s': round(t_matched, 3),
        'unacked_topics': unacked,
    }
    text = json.dumps(report)
    print(json.dumps({k: v for k, v in report.items() if k != 'keys'}), flush=True)
    if args.report:
        with open(args.report, 'w') as f:
            f.write(text + '\n')
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
