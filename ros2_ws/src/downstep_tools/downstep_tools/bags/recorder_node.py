"""The MCAP recorder node: raw subscriptions to the graph's topics, written as received."""

import argparse
from dataclasses import dataclass
import datetime
import os
from pathlib import Path
import signal
import sys
import time

from .bag_writer import COMPRESSIONS, BagWriter, counts_path
from .cdr import leading_stamp_ns
from .graph_topics import GRAPH_TOPICS, TopicQos, adapt_qos
from .recorder import TopicSelection, compatible, fastdds_profile_xml, subscription_qos
from .schema import TypeName

DESCRIPTION = """\
Record ROS 2 topics into an MCAP bag (ros2 profile, ros2msg schemas, CDR as received; chunked,
indexed, compressed). Topics of the graph (README) are subscribed at start with their QoS; other
topics when a publisher shows up, with a QoS adapted to the publishers. SIGINT or SIGTERM (or
--duration) closes the bag properly; the message counts per topic are printed and written to
<bag>.counts.json, with the gaps in the publishers' sequence numbers (lost messages). log_time
is the DDS receive time; publish_time the header stamp of stamped types (sim time in the graph;
see --publish-time). For a complete bag start the recorder before the graph: a publisher that
starts sending within ~0.3 s of matching the recorder can lose its first messages."""


@dataclass
class _Recorded:
    topic: str
    type_name: str
    qos: TopicQos  # what the subscription asked for
    subscription: object


PUBLISH_TIMES = ('header', 'source', 'receive')


class Recorder:
    """Owns the raw subscriptions of one node and feeds a BagWriter; `discover()` adds topics.

    `spin_once` waits for messages and writes them: log_time = the DDS receive time,
    publish_time = the header stamp of stamped types ('header'; other types: receive time),
    the publisher's source time ('source') or the receive time ('receive').
    """

    def __init__(
        self,
        node,
        writer: BagWriter,
        selection: TopicSelection,
        depth: int,
        publish_time: str = 'header',
        log=print,
    ):
        if publish_time not in PUBLISH_TIMES:
            raise ValueError(f'publish_time {publish_time!r} not one of {PUBLISH_TIMES}')
        self._node = node
        self._drainer = SubscriptionDrainer(node.context)
        self._publish_time = publish_time
        self._writer = writer
        self._selection = selection
        self._depth = depth
        self._log = log
        self._recorded: dict[str, _Recorded] = {}
        self._skipped: set[str] = set()

    @property
    def topics(self) -> list[str]:
        return sorted(self._recorded)

    def spin_once(self, timeout_s: float, batch_delay_s: float = 0.0) -> int:
        return self._drainer.spin_once(timeout_s, batch_delay_s)

    def drain(self) -> int:
        return self._drainer.drain_all()

    def subscribe_known(self) -> None:
        for topic in self._selection.known_up_front():
            spec = GRAPH_TOPICS[topic]
            self._subscribe(topic, spec.type_name, [])

    def discover(self) -> None:
        """Subscribe to new topics that have publishers; re-subscribe if a QoS is incompatible."""
        from .conversions import topic_qos_of_endpoint

        for topic, types in self._node.get_topic_names_and_types():
            if not self._selection.wants(topic) or topic in self._skipped:
                continue
            if len(types) != 1:
                self._skip(topic, f'has {len(types)} types {types}: not recorded')
                continue
            infos = self._node.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            offered = [topic_qos_of_endpoint(i.qos_profile) for i in infos]
            recorded = self._recorded.get(topic)
            if recorded is None:
                self._subscribe(topic, types[0], offered)
            elif recorded.type_name != types[0]:
                self._skip(
                    topic,
                    f'publishers use type {types[0]}, recorded as '
                    f'{recorded.type_name}: later publishers ignored',
                )
            elif not all(compatible(recorded.qos, q) for q in offered):
                self._log(
                    f'recorder: {topic}: a publisher QoS is incompatible with the '
                    'subscription: re-subscribing with an adapted QoS'
                )
                self._drainer.remove(recorded.subscription)
                self._node.destroy_subscription(recorded.subscription)
                del self._recorded[topic]
                self._subscribe(topic, types[0], offered)

    def _skip(self, topic: str, why: str) -> None:
        self._skipped.add(topic)
        self._log(f'recorder: {topic} {why}')

    def _subscribe(self, topic: str, type_name: str, offered: list[TopicQos]) -> None:
        from .conversions import has_leading_stamp, message_class, qos_profile

        qos = subscription_qos(topic, offered, self._depth)
        if qos is None:
            return
        try:
            msg_class = message_class(type_name)
            # The channel metadata holds what the publishers offer, as rosbag2 writes it.
            offered_qos = adapt_qos(offered) if offered else GRAPH_TOPICS[topic].qos
            channel_id = self._writer.add_topic(topic, type_name, offered_qos)
        except ValueError as exc:  # SchemaError is a ValueError
            self._skip(topic, f'cannot be recorded: {exc}')
            return
        subscription = self._node.create_subscription(
            msg_class, topic, _never_called, qos_profile(qos), raw=True
        )
        stamped = self._publish_time == 'header' and has_leading_stamp(msg_class)
        self._drainer.add(subscription, self._make_handler(channel_id, stamped))
        self._recorded[topic] = _Recorded(topic, TypeName.parse(type_name).full, qos, subscription)
        self._log(
            f'recorder: recording {topic} [{type_name}] '
            f'{"reliable" if qos.reliable else "best_effort"}'
            f'{", transient_local" if qos.transient_local else ""}, depth {qos.depth}'
        )

    def _make_handler(self, channel_id: int, stamped: bool):
        write = self._writer.write
        publish_time = self._publish_time

        def handle(data: bytes, info: dict) -> None:
            t_ns = info['received_timestamp'] or time.time_ns()
            if stamped:
                stamp = leading_stamp_ns(data)
                t_pub = t_ns if stamp is None else stamp
            elif publish_time == 'source':
                t_pub = info['source_timestamp'] or t_ns
            else:
                t_pub = t_ns
            write(channel_id, data, t_ns, t_pub, info['publication_sequence_number'])

        return handle

    def destroy(self) -> None:
        for recorded in self._recorded.values():
            self._drainer.remove(recorded.subscription)
            self._node.destroy_subscription(recorded.subscription)
        self._recorded.clear()


def _never_called(_msg) -> None:
    raise AssertionError(
        'recorder subscriptions are drained by SubscriptionDrainer, not by an executor'
    )


class SubscriptionDrainer:
    """Waits on raw subscriptions and takes everything each one holds when it wakes.

    Much cheaper than an executor at kHz rates on this machine: rclpy's EventsExecutor costs
    about 60 us per message (one wake-up per message); waiting, pausing `batch_delay_s` and
    draining every ready subscription costs about 25 us per message. Uses rclpy's wait set
    bindings (`rclpy.impl.implementation_singleton`), as rclpy's own executors do.
    """

    def __init__(self, context):
        self._context = context
        self._entries: dict[int, tuple] = {}  # handle pointer -> (subscription, handler)
        self._wait_set = None

    def add(self, subscription, handler) -> None:
        self._entries[subscription.handle.pointer] = (subscription, handler)
        self._wait_set = None

    def remove(self, subscription) -> None:
        self._entries.pop(subscription.handle.pointer, None)
        self._wait_set = None

    def spin_once(self, timeout_s: float, batch_delay_s: float = 0.0) -> int:
        """Wait up to `timeout_s` for messages, then take all; returns how many were taken."""
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        if not self._entries:
            time.sleep(timeout_s)
            return 0
        if self._wait_set is None:
            self._wait_set = _rclpy.WaitSet(
                len(self._entries), 0, 0, 0, 0, 0, self._context.handle
            )
        wait_set = self._wait_set
        wait_set.clear_entities()
        for subscription, _ in self._entries.values():
            wait_set.add_subscription(subscription.handle)
        wait_set.wait(int(timeout_s * 1e9))
        ready = wait_set.get_ready_entities('subscription')
        if not ready:
            return 0
        if batch_delay_s > 0:
            time.sleep(batch_delay_s)
        taken = 0
        for pointer in ready:
            taken += self._drain(*self._entries[pointer])
        return taken

    def drain_all(self) -> int:
        """Take whatever every subscription holds now, without waiting."""
        return sum(self._drain(sub, handler) for sub, handler in list(self._entries.values()))

    @staticmethod
    def _drain(subscription, handler) -> int:
        taken = 0
        msg_type = subscription.msg_type
        handle = subscription.handle
        with handle:
            while True:
                taken_msg = handle.take_message(msg_type, True)
                if taken_msg is None:
                    return taken
                handler(*taken_msg)
                taken += 1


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
        '--publish-time',
        choices=PUBLISH_TIMES,
        default='header',
        help='MCAP publish_time: header stamp of stamped types (default), '
        "the publisher's source time, or the receive time",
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


def format_counts(counts: dict[str, int]) -> str:
    width = max((len(t) for t in counts), default=5)
    lines = [f'  {topic:<{width}}  {n:>9d}' for topic, n in counts.items()]
    lines.append(f'  {"total":<{width}}  {sum(counts.values()):>9d}')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stop = {'why': None}

    def on_signal(signum, _frame):
        stop['why'] = signal.Signals(signum).name

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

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
        log=lambda text: print(text, flush=True),
    )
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
            if now >= t_discover:
                recorder.discover()
                t_discover = now + args.discovery_period
            if args.duration is not None and now - t_start >= args.duration:
                stop['why'] = 'duration'
        # Take what the subscriptions already hold (received before the stop) before closing.
        recorder.drain()
    except Exception as exc:  # noqa: BLE001 - the bag must be closed whatever happened
        print(f'recorder: error: {exc!r}', file=sys.stderr, flush=True)
        status = 1
    finally:
        recorder.destroy()
        summary = writer.close(
            stopped_by=stop['why'], wall_duration_s=round(time.monotonic() - t_start, 3)
        )
        gaps = {t: n for t, n in summary.sequence_gaps.items() if n}  # None: several publishers
        print(
            f'recorder: closed {args.output} (stopped by {stop["why"]}); messages:\n'
            f'{format_counts(summary.counts)}\n'
            + (
                f'recorder: WARNING: publisher sequence gaps (messages lost): {gaps}\n'
                if gaps
                else ''
            )
            + f'recorder: counts in {counts_path(args.output)}',
            flush=True,
        )
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
