"""The recorder's subscriptions: the graph's topics subscribed raw with their QoS, discovery of
other topics, and the drain that hands every received message to the bag writer as received."""

from dataclasses import dataclass
import time

from .bag_writer import BagWriter
from .cdr import leading_stamp_ns
from .graph_topics import GRAPH_TOPICS, TopicQos, adapt_qos
from .recorder import TopicSelection, compatible, subscription_qos
from .schema import TypeName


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
