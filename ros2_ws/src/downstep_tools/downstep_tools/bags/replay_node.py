"""The replay node: republishes a bag's serialized messages, /clock included, paced by log time."""

import argparse
from pathlib import Path
import sys
import time

from downstep_tools.stopping import stop_on_signals

from .recover import bag_problem
from .replay import Pacer, bag_channels, iter_bag_messages

DESCRIPTION = """\
Republish an MCAP bag through rclpy as serialized bytes (no decoding), /clock from the bag, so
that nodes with use_sim_time (or a test) can consume it. Messages go out in log-time order,
paced by log time / RATE (the recorder's log time is the sim clock: RATE 1 replays a run in its
sim time, whatever its real-time factor was). Each topic is published with the QoS recorded in
the bag (else the graph's), with a deeper history (--queue-depth) so slow subscribers of
reliable topics lose nothing. Stops at the end of the bag (or, with --loop, on SIGINT/SIGTERM)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='replay_bag.sh',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument('bag', type=Path, help='the .mcap file')
    parser.add_argument(
        '--rate',
        '-r',
        type=float,
        default=1.0,
        help='playback speed factor (default 1; inf = as fast as possible)',
    )
    parser.add_argument(
        '--topics',
        nargs='+',
        metavar='TOPIC',
        default=None,
        help='replay only these topics (default: all in the bag)',
    )
    parser.add_argument('--loop', '-l', action='store_true', help='replay again and again')
    parser.add_argument(
        '--delay',
        type=float,
        default=1.0,
        metavar='S',
        help='wait S s after creating the publishers, for discovery (default 1)',
    )
    parser.add_argument(
        '--wait-for-subscribers',
        type=float,
        default=0.0,
        metavar='S',
        help='before that, wait up to S s until every topic has a subscriber '
        '(default 0: do not wait)',
    )
    parser.add_argument(
        '--queue-depth',
        type=int,
        default=1000,
        metavar='N',
        help='least history depth of each publisher (default 1000)',
    )
    parser.add_argument('--node-name', default='replay')
    return parser


def parse_args(argv):
    parser = build_parser()
    args = parser.parse_args(argv)
    problem = bag_problem(args.bag)
    if problem:  # one line, not argparse's usage: a truncated bag points to recover_bag.py
        print(f'replay_bag: error: {problem}', file=sys.stderr)
        sys.exit(2)
    if not args.rate > 0:
        parser.error(f'--rate must be > 0 (inf: as fast as possible), got {args.rate}')
    if args.delay < 0 or args.wait_for_subscribers < 0:
        parser.error('--delay and --wait-for-subscribers must be >= 0 s')
    if args.queue_depth < 1:
        parser.error(f'--queue-depth must be >= 1, got {args.queue_depth}')
    try:
        channels = bag_channels(args.bag)
    except Exception as exc:  # noqa: BLE001 - any unreadable bag is a usage error here
        parser.error(f'cannot read {args.bag}: {exc}')
    known = {c.topic for c in channels}
    if args.topics is not None:
        unknown = [t for t in args.topics if t not in known]
        if unknown:
            parser.error(f'topics not in the bag: {unknown}; the bag has: {sorted(known)}')
        channels = [c for c in channels if c.topic in args.topics]
    if not channels:
        parser.error(f'{args.bag} has no topics to replay')
    args.channels = channels
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import rclpy
    from rclpy.duration import Duration
    from rclpy.signals import SignalHandlerOptions

    from .conversions import message_class, qos_profile

    stop = stop_on_signals()

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(args.node_name)
    publishers, sent = {}, {}
    status = 0
    try:
        for channel in args.channels:
            try:
                msg_class = message_class(channel.type_name)
            except ValueError as exc:
                print(f'replay: skipping {channel.topic}: {exc}', file=sys.stderr, flush=True)
                continue
            publishers[channel.topic] = node.create_publisher(
                msg_class,
                channel.topic,
                qos_profile(channel.qos, max(channel.qos.depth, args.queue_depth)),
            )
            sent[channel.topic] = 0
        if '/clock' not in publishers:
            print(
                'replay: WARNING: no /clock replayed: nodes with use_sim_time will not run',
                file=sys.stderr,
                flush=True,
            )
        topics = sorted(publishers)
        print(f'replay: {args.bag}: {len(topics)} topics at rate {args.rate}', flush=True)
        deadline = time.monotonic() + args.wait_for_subscribers
        while (
            time.monotonic() < deadline
            and stop['why'] is None
            and any(p.get_subscription_count() == 0 for p in publishers.values())
        ):
            time.sleep(0.01)
        time.sleep(args.delay)
        t_start = time.monotonic()
        loops = 0
        while stop['why'] is None:
            pacer = None
            for topic, t_log_ns, data in iter_bag_messages(args.bag, topics):
                if stop['why'] is not None:
                    break
                if pacer is None:
                    pacer = Pacer(t_log_ns, time.monotonic(), args.rate)
                delay = pacer.wall_time_s(t_log_ns) - time.monotonic()
                if delay > 0.0005:
                    time.sleep(delay)
                publishers[topic].publish(data)
                sent[topic] += 1
            loops += 1
            if not args.loop:
                break
        t_end = time.monotonic()
        unacked = [
            topic
            for topic, publisher in publishers.items()  # best effort: at once
            if not publisher.wait_for_all_acked(Duration(seconds=5.0))
        ]
        print(
            f'replay: done ({loops} pass{"es" if loops != 1 else ""} in '
            f'{t_end - t_start:.2f} s, stopped by {stop["why"] or "end of bag"}); published:',
            flush=True,
        )
        for topic in topics:
            print(f'  {topic:<32} {sent[topic]:>9d}', flush=True)
        if unacked:
            print(
                f'replay: WARNING: not acknowledged by every subscriber within 5 s: {unacked}',
                file=sys.stderr,
                flush=True,
            )
    except Exception as exc:  # noqa: BLE001
        print(f'replay: error: {exc!r}', file=sys.stderr, flush=True)
        status = 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return status
