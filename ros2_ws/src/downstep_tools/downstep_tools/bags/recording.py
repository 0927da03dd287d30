"""The recorder's subscriptions: the graph's topics subscribed raw with their QoS, discovery of
other topics, and the drain that hands every received message, in the order received, to the
log clock and the bag writer."""

from dataclasses import dataclass
from operator import itemgetter
import time

from downstep_common.command_channel import is_channel_topic, topic_of

from .bag_writer import BagWriter
from .cdr import leading_stamp_ns
from .graph_topics import GRAPH_TOPICS, START_COMMAND, START_TOPICS, TopicQos, adapt_qos
from .log_clock import LogClock
from .recorder import TopicSelection, compatible, subscription_qos
from .schema import TypeName

CLOCK_TOPIC = '/clock'


@dataclass
class _Recorded:
    topic: str
    type_name: str
    qos: TopicQos  # what the subscription asked for
    subscription: object


PUBLISH_TIMES = ('receive', 'header', 'source')


class Recorder:
    """Owns the raw subscriptions of one node and feeds a BagWriter; `discover()` adds topics.

    `spin_once` waits for messages and writes them in the order received (DDS receive time,
    across topics): log_time = the sim clock at receipt (`log_time` 'clock': the latest /clock
    received, see log_clock.LogClock; /clock is subscribed for that even when not recorded) or
    the receive time ('receive'); publish_time = the receive time (wall clock, 'receive'), the
    header stamp of stamped types ('header'; other types: receive time) or the publisher's
    source time ('source').
    """

    def __init__(
        self,
        node,
        writer: BagWriter,
        selection: TopicSelection,
        depth: int,
        publish_time: str = 'receive',
        log_time: str = 'clock',
        log=print,
    ):
        if publish_time not in PUBLISH_TIMES:
            raise ValueError(f'publish_time {publish_time!r} not one of {PUBLISH_TIMES}')
        self._node = node
        self._drainer = SubscriptionDrainer(node.context)
        self._publish_time = publish_time
        self._writer = writer
        self.log_clock = LogClock(writer.write, log_time)
        self._selection = selection
        self._depth = depth
        self._log = log
        self._recorded: dict[str, _Recorded] = {}
        self._skipped: set[str] = set()
        self._hash_warned: set[str] = set()
        self._clock_only = None  # the /clock subscription when /clock is not recorded
        self.received: set[str] = set()  # topics with at least one message received

    @property
    def topics(self) -> list[str]:
        return sorted(self._recorded)

    def start_topics_missing(self) -> list[str]:
        """The recorded START_TOPICS topics without a message received yet; none: the graph's
        pre-start messages reach this recorder (the start gate may open)."""
        missing = [t for t in START_TOPICS if t in self._recorded and t not in self.received]
        if self._selection.wants(topic_of(1)) and not any(
            is_channel_topic(t) for t in self.received
        ):
            missing.append(START_COMMAND)
        return missing

    def spin_once(self, timeout_s: float, batch_delay_s: float = 0.0) -> int:
        return self._drainer.spin_once(timeout_s, batch_delay_s)

    def drain(self) -> int:
        return self._drainer.drain_all()

    def finish(self) -> dict:
        """Take what the subscriptions hold, write what waits for a /clock; the time facts."""
        self._drainer.drain_all()
        self.log_clock.finish()
        if self.log_clock.fallback is not None:
            self._log(
                f'recorder: WARNING: log_time is the receive time (wall clock): '
                f'{self.log_clock.fallback}'
            )
        return self.log_clock.facts()

    def subscribe_known(self) -> None:
        for topic in self._selection.known_up_front():
            spec = GRAPH_TOPICS[topic]
            self._subscribe(topic, spec.type_name, [])
        if self.log_clock.mode == 'clock' and not self._selection.wants(CLOCK_TOPIC):
            self._subscribe_clock_only()

    def _subscribe_clock_only(self) -> None:
        """/clock for the log time alone (not recorded): best effort, as rclpy's time source
        subscribes, so that it matches any /clock publisher."""
        from rosgraph_msgs.msg import Clock

        from .conversions import qos_profile

        self._clock_only = self._node.create_subscription(
            Clock,
            CLOCK_TOPIC,
            _never_called,
            qos_profile(TopicQos(reliable=False, depth=self._depth)),
            raw=True,
        )
        clock = self.log_clock.clock

        def on_clock(data: bytes, _info: dict) -> None:
            t_ns = leading_stamp_ns(data)
            if t_ns is not None:
                clock(t_ns)

        self._drainer.add(self._clock_only, on_clock)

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
            hashes = {h for h in (str(i.topic_type_hash) for i in infos) if h != 'INVALID'}
            recorded = self._recorded.get(topic)
            if recorded is None:
                self._subscribe(
                    topic, types[0], offered, hashes.pop() if len(hashes) == 1 else None
                )
                continue
            recorded_hash = self._writer.type_hash(topic)
            if hashes - {recorded_hash} and topic not in self._hash_warned:
                self._hash_warned.add(topic)
                self._log(
                    f'recorder: WARNING: {topic}: publishers offer type hash '
                    f'{sorted(hashes)}, the bag records {recorded_hash or "none"} '
                    '(another version of the message definition?)'
                )
            if recorded.type_name != types[0]:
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

    def _subscribe(
        self,
        topic: str,
        type_name: str,
        offered: list[TopicQos],
        type_hash: str | None = None,
    ) -> None:
        from .conversions import has_leading_stamp, message_class, qos_profile

        qos = subscription_qos(topic, offered, self._depth)
        if qos is None:
            return
        try:
            msg_class = message_class(type_name)
            # The channel metadata holds what the publishers offer, as rosbag2 writes it.
            offered_qos = adapt_qos(offered) if offered else GRAPH_TOPICS[topic].qos
            channel_id = self._writer.add_topic(topic, type_name, offered_qos, type_hash)
        except ValueError as exc:  # SchemaError is a ValueError
            self._skip(topic, f'cannot be recorded: {exc}')
            return
        subscription = self._node.create_subscription(
            msg_class, topic, _never_called, qos_profile(qos), raw=True
        )
        stamped = self._publish_time == 'header' and has_leading_stamp(msg_class)
        self._drainer.add(
            subscription, self._make_handler(channel_id, stamped, topic == CLOCK_TOPIC, topic)
        )
        self._recorded[topic] = _Recorded(topic, TypeName.parse(type_name).full, qos, subscription)
        self._log(
            f'recorder: recording {topic} [{type_name}] '
            f'{"reliable" if qos.reliable else "best_effort"}'
            f'{", transient_local" if qos.transient_local else ""}, depth {qos.depth}, '
            f'type hash {self._writer.type_hash(topic) or "unknown"}'
        )

    def _make_handler(self, channel_id: int, stamped: bool, is_clock: bool, topic: str):
        message = self.log_clock.message
        clock = self.log_clock.clock
        publish_time = self._publish_time
        received = self.received

        def handle(data: bytes, info: dict) -> None:
            t_ns = info['received_timestamp'] or time.time_ns()
            if stamped:
                stamp = leading_stamp_ns(data)
                # a negative stamp is legal ROS but no MCAP time (uint64): the receive time
                t_pub = t_ns if stamp is None or stamp < 0 else stamp
            elif publish_time == 'source':
                t_pub = info['source_timestamp'] or t_ns
            else:
                t_pub = t_ns
            if is_clock:
                t_clock = leading_stamp_ns(data)  # rosgraph_msgs/Clock: a Time first
                if t_clock is not None:
                    clock(max(t_clock, 0))  # a negative /clock logs at 0 (MCAP times are >= 0)
            message(channel_id, data, t_ns, t_pub, info['publication_sequence_number'])
            received.add(topic)

        return handle

    def destroy(self) -> None:
        for recorded in self._recorded.values():
            self._drainer.remove(recorded.subscription)
            self._node.destroy_subscription(recorded.subscription)
        self._recorded.clear()
        if self._clock_only is not None:
            self._drainer.remove(self._clock_only)
            self._node.destroy_subscription(self._clock_only)
            self._clock_only = None


def _never_called(_msg) -> None:
    raise AssertionError(
        'recorder subscriptions are drained by SubscriptionDrainer, not by an executor'
    )


class SubscriptionDrainer:
    """Waits on raw subscriptions and takes everything each one holds when it wakes; the
    handlers get the batch in the order received (by DDS receive time, across subscriptions).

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
        ready = self._wait(timeout_s)
        if not ready:
            return 0
        if batch_delay_s > 0:
            time.sleep(batch_delay_s)
            ready = self._wait(0.0)  # with what arrived meanwhile on other subscriptions
        return self._dispatch([self._entries[pointer] for pointer in ready])

    def _wait(self, timeout_s: float) -> list:
        wait_set = self._wait_set
        wait_set.clear_entities()
        for subscription, _ in self._entries.values():
            wait_set.add_subscription(subscription.handle)
        wait_set.wait(int(timeout_s * 1e9))
        return wait_set.get_ready_entities('subscription')

    def drain_all(self) -> int:
        """Take whatever every subscription holds now, without waiting."""
        return self._dispatch(list(self._entries.values()))

    @staticmethod
    def _dispatch(entries) -> int:
        batch = []
        for subscription, handler in entries:
            msg_type = subscription.msg_type
            handle = subscription.handle
            with handle:
                while True:
                    taken_msg = handle.take_message(msg_type, True)
                    if taken_msg is None:
                        break
                    data, info = taken_msg
                    batch.append((info['received_timestamp'], handler, data, info))
        batch.sort(key=itemgetter(0))  # stable: one subscription's order is kept on ties
        for _, handler, data, info in batch:
            handler(data, info)
        return len(batch)
