"""The MCAP recorder process: its command line, the Fast DDS set-up and the record loop (the
subscriptions are recording.Recorder)."""

import argparse
import datetime
import os
from pathlib import Path
import sys
import time

from downstep_tools.stopping import stop_on_signals

from .bag_writer import COMPRESSIONS, BagWriter, counts_path
from .graph_topics import RECORDER_READY_TOPIC
from .log_clock import LOG_TIMES
from .recorder import TopicSelection, fastdds_profile_xml
from .recording import PUBLISH_TIMES, Recorder

DESCRIPTION = """\
Record ROS 2 topics into an MCAP bag (ros2 profile, ros2msg schemas, CDR as received; chunked,
indexed, compressed). Topics of the graph (GRAPH.md) are subscribed at start with their QoS; other
topics when a publisher shows up, with a QoS adapted to the publishers. SIGINT or SIGTERM (or
--duration) closes the bag properly; the message counts per topic are printed and written to
<bag>.counts.json, with the gaps in the publishers' sequence numbers (lost messages). log_time
is the sim clock at receipt: the latest /clock received (subscribed for that even when not
recorded), never decreasing; messages received before the first /clock are written at its time
(without any /clock: at their receive time; see --log-time). publish_time is the wall receive
time (see --publish-time). Channels carry rosbag2's offered_qos_profiles and topic_type_hash.
The open chunk is written out, and the file flushed, every 0.5 s of log time (or --chunk-size
bytes): a recorder killed at any moment leaves whole chunks, which scripts/recover_bag.py turns
into a complete bag. Once a message of each graph topic published before the graph's first step
has arrived (the bridge's state 0, the controller's and the planner's answers), the recorder
sends one latched /recorder/ready: a bridge with wait_for_recorder steps only then."""


def default_bag_path() -> Path:
    from downstep_tools.paths import REPO_ROOT

    stamp = datetime.datetime.now().strftime('%Y%m%d_%H%M%S')
    return REPO_ROOT / 'bags' / f'recording_{stamp}.mcap'


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='record_bag.py',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument('topics', nargs='*', metavar='TOPIC', help='topics to record')
    parser.add_argument(
        '--all',
        '-a',
        action='store_true',
        help='record every topic (but /rosout, /parameter_events)',
    )
    parser.add_argument('--exclude', metavar='REGEX', help='do not record matching topics')
    parser.add_argument(
        '--output',
        '-o',
        type=Path,
        default=None,
        help='bag file (.mcap); default bags/recording_<date>_<time>.mcap',
    )
    parser.add_argument('--overwrite', action='store_true', help='replace an existing bag')
    parser.add_argument(
        '--duration',
        type=float,
        default=None,
        metavar='S',
        help='stop after S seconds of wall time (default: until SIGINT/SIGTERM)',
    )
    parser.add_argument(
        '--compression',
        choices=COMPRESSIONS,
        default='auto',
        help='chunk compression; auto = zstd if installed, else lz4',
    )
    parser.add_argument(
        '--chunk-size',
        type=int,
        default=4 * 1024 * 1024,
        metavar='BYTES',
        help='uncompressed chunk size (default 4 MiB)',
    )
    parser.add_argument(
        '--queue-depth',
        type=int,
        default=2000,
        metavar='N',
        help='history depth of each subscription, the buffer that absorbs '
        'bursts (default 2000: 1 s at 2 kHz)',
    )
    parser.add_argument(
        '--discovery-period',
        type=float,
        default=0.2,
        metavar='S',
        help='how often the graph is searched for new topics (default 0.2 s)',
    )
    parser.add_argument(
        '--log-time',
        choices=LOG_TIMES,
        default='clock',
        help='MCAP log_time: the sim clock at receipt (latest /clock; default) or the '
        'receive time (wall clock, for graphs without /clock)',
    )
    parser.add_argument(
        '--publish-time',
        choices=PUBLISH_TIMES,
        default='receive',
        help='MCAP publish_time: the receive time (wall clock; default), the header stamp '
        "of stamped types, or the publisher's source time",
    )
    parser.add_argument(
        '--batch-delay',
        type=float,
        default=0.002,
        metavar='S',
        help='pause after a wake-up so that messages are taken in batches '
        '(default 0.002 s; CPU cost halves, nothing is lost)',
    )
    parser.add_argument(
        '--shm-queue',
        type=int,
        default=8192,
        metavar='N',
        help='Fast DDS shared-memory receive queue of the recorder [messages] '
        '(default 8192, about 0.5 s at 16 k msg/s; 0: Fast DDS default 512)',
    )
    parser.add_argument(
        '--ready-file',
        type=Path,
        default=None,
        help='touch this file once the initial subscriptions exist',
    )
    parser.add_argument('--node-name', default='recorder')
    return parser


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.selection = TopicSelection(tuple(args.topics), args.all, args.exclude)
    except ValueError as exc:
        parser.error(str(exc))
    if args.duration is not None and not args.duration > 0:
        parser.error(f'--duration must be > 0 s, got {args.duration}')
    if args.shm_queue < 0:
        parser.error(f'--shm-queue must be >= 0, got {args.shm_queue}')
    if args.queue_depth < 1:
        parser.error(f'--queue-depth must be >= 1, got {args.queue_depth}')
    if not 0 <= args.batch_delay <= 0.05:
        parser.error(f'--batch-delay must be in [0, 0.05] s, got {args.batch_delay}')
    if not args.discovery_period > 0:
        parser.error(f'--discovery-period must be > 0 s, got {args.discovery_period}')
    if args.output is None:
        args.output = default_bag_path()
    if args.output.exists() and not args.overwrite:
        parser.error(f'{args.output} exists; pass --overwrite to replace it')
    return args


READY_NOTE_S = 10.0  # the recorder says which start topics it still waits for after this [s]
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def configure_fastdds(port_queue_capacity: int, directory: Path, log=print) -> Path | None:
    """Point this process's Fast DDS at a profile with a deep SHM receive queue (before
    rclpy.init); not if another RMW is selected or the user has a profile of their own."""
    rmw = os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if port_queue_capacity <= 0 or not rmw.startswith('rmw_fastrtps'):
        return None
    own = [v for v in PROFILE_VARIABLES if os.environ.get(v)]
    if own:
        log(f'recorder: using your Fast DDS profile ({own[0]}); SHM queue not deepened')
        return None
    localhost = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '') == 'LOCALHOST'
    path = directory / f'.recorder_fastdds_{os.getpid()}.xml'
    path.write_text(fastdds_profile_xml(port_queue_capacity, localhost))
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
    return path


def publish_ready(node):
    """The start gate: one latched std_msgs/Empty on /recorder/ready (the bridge's
    wait_for_recorder steps from then on); returns the publisher, kept for late subscribers."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Empty

    pub = node.create_publisher(
        Empty,
        RECORDER_READY_TOPIC,
        QoSProfile(
            depth=1,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        ),
    )
    pub.publish(Empty())
    print(f'recorder: ready: the start topics arrive ({RECORDER_READY_TOPIC} sent)', flush=True)
    return pub


def format_counts(counts: dict[str, int]) -> str:
    width = max((len(t) for t in counts), default=5)
    lines = [f'  {topic:<{width}}  {n:>9d}' for topic, n in counts.items()]
    lines.append(f'  {"total":<{width}}  {sum(counts.values()):>9d}')
    return '\n'.join(lines)


def describe_gaps(gaps: dict, heads: dict) -> str:
    """Warning lines on the messages missing by the publishers' sequence numbers: lost after
    the first recorded one, and published before it (the head); '' when none is missing."""
    lost = {t: n - (heads.get(t) or 0) for t, n in gaps.items() if n}  # None: several publishers
    lost = {t: n for t, n in lost.items() if n}
    head = {t: n for t, n in heads.items() if n}
    text = ''
    if lost:
        text += f'recorder: WARNING: publisher sequence gaps (messages lost): {lost}\n'
    if head:
        text += (
            'recorder: WARNING: messages published before the first one recorded (the '
            f'head, missing from the bag): {head}\n'
        )
    return text


def describe_time_axis(counts: dict) -> str:
    """One line on the bag's timeline from its counts (log-time span against the wall span)."""
    if counts.get('start_time_ns') is None:
        return 'log time: no messages'
    span_s = (counts['end_time_ns'] - counts['start_time_ns']) * 1e-9
    kind = 'sim clock' if counts.get('log_time') == 'sim_clock' else 'receive time'
    text = f'log time: {kind}, {span_s:.3f} s'
    if counts.get('receive_start_time_ns') is not None:
        wall_s = (counts['receive_end_time_ns'] - counts['receive_start_time_ns']) * 1e-9
        text += f' (received over {wall_s:.3f} s of wall time)'
    if counts.get('held_before_first_clock'):
        text += f', {counts["held_before_first_clock"]} messages received before the first /clock'
    if counts.get('clock_regressions'):
        text += f', /clock went back {counts["clock_regressions"]} times'
    return text


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stop = stop_on_signals()

    args.output.parent.mkdir(parents=True, exist_ok=True)
    profile = configure_fastdds(
        args.shm_queue, args.output.parent, log=lambda text: print(text, flush=True)
    )
    try:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node(args.node_name)
    finally:
        if profile is not None:
            profile.unlink(missing_ok=True)  # read at participant creation
    writer = BagWriter(args.output, compression=args.compression, chunk_size=args.chunk_size)
    recorder = Recorder(
        node,
        writer,
        args.selection,
        args.queue_depth,
        publish_time=args.publish_time,
        log_time=args.log_time,
        log=lambda text: print(text, flush=True),
    )
    time_facts = {}
    ready_pub = None  # the start gate: /recorder/ready once the pre-start messages arrive
    noted = False
    status = 0
    t_start = time.monotonic()
    try:
        recorder.subscribe_known()
        recorder.discover()
        t_discover = time.monotonic() + args.discovery_period
        print(f'recorder: writing {args.output} ({writer.compression})', flush=True)
        if args.ready_file is not None:
            args.ready_file.write_text(f'{os.getpid()}\n')
        while stop['why'] is None:
            recorder.spin_once(0.05, args.batch_delay)
            now = time.monotonic()
            if ready_pub is None:
                missing = recorder.start_topics_missing()
                if not missing:
                    ready_pub = publish_ready(node)
                elif now - t_start > READY_NOTE_S and not noted:
                    noted = True  # a gated bridge steps only once these arrive
                    print(
                        f'recorder: not ready after {READY_NOTE_S:g} s: no {missing} yet',
                        flush=True,
                    )
            if now >= t_discover:
                recorder.discover()
                t_discover = now + args.discovery_period
            if args.duration is not None and now - t_start >= args.duration:
                stop['why'] = 'duration'
        # Take what the subscriptions already hold (received before the stop) before closing.
        time_facts = recorder.finish()
    except Exception as exc:  # noqa: BLE001 - the bag must be closed whatever happened
        print(f'recorder: error: {exc!r}', file=sys.stderr, flush=True)
        status = 1
    finally:
        if not time_facts:  # the loop failed: still write what waits for a /clock
            recorder.log_clock.finish()
            time_facts = recorder.log_clock.facts()
        recorder.destroy()
        if ready_pub is not None:
            node.destroy_publisher(ready_pub)
        summary = writer.close(
            stopped_by=stop['why'],
            wall_duration_s=round(time.monotonic() - t_start, 3),
            **time_facts,
        )
        print(
            f'recorder: closed {args.output} (stopped by {stop["why"]}); messages:\n'
            f'{format_counts(summary.counts)}\n'
            + describe_gaps(summary.sequence_gaps, summary.head_missing)
            + f'recorder: {describe_time_axis(summary.to_dict())}\n'
            + f'recorder: counts in {counts_path(args.output)}',
            flush=True,
        )
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
