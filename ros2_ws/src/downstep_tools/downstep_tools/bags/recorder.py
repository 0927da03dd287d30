"""What the recorder subscribes to and with which QoS (pure decisions; the node is thin)."""

from dataclasses import dataclass
import re

from .graph_topics import GRAPH_TOPICS, IGNORED_TOPICS, TopicQos, adapt_qos


def compatible(subscription: TopicQos, publisher: TopicQos) -> bool:
    """DDS request/offered rule: a reliable reader needs a reliable writer, and a
    transient_local reader needs a transient_local writer."""
    if subscription.reliable and not publisher.reliable:
        return False
    return not (subscription.transient_local and not publisher.transient_local)


@dataclass(frozen=True)
class TopicSelection:
    """Which topics to record: an explicit list, or every topic (`record_all`) but the ignored."""

    topics: tuple[str, ...] = ()
    record_all: bool = False
    exclude: str | None = None  # regular expression on the topic name

    def __post_init__(self):
        if not self.record_all and not self.topics:
            raise ValueError('nothing to record: give topic names or --all')
        for topic in self.topics:
            if not topic.startswith('/'):
                raise ValueError(f'topic names must be absolute, got {topic!r}')
        if self.exclude is not None:
            try:
                re.compile(self.exclude)
            except re.error as exc:
                raise ValueError(
                    f'--exclude {self.exclude!r} is not a regular expression: {exc}'
                ) from exc

    def wants(self, topic: str) -> bool:
        if self.exclude is not None and re.search(self.exclude, topic):
            return False
        if self.record_all:
            return topic not in IGNORED_TOPICS
        return topic in self.topics

    def known_up_front(self) -> list[str]:
        """Topics to subscribe to at start, before any publisher is seen: the graph's topics
        (their type and QoS are known), so nothing the graph publishes early is missed."""
        names = GRAPH_TOPICS if self.record_all else [t for t in self.topics if t in GRAPH_TOPICS]
        return [t for t in names if self.wants(t)]


def subscription_qos(topic: str, offered: list[TopicQos], depth: int) -> TopicQos | None:
    """The QoS to subscribe to `topic` with, `depth` deep at least; None: wait for a publisher.

    With publishers: adapted to all of them (rosbag2's rule). Without: the graph's QoS of a
    graph topic, else None (an unknown topic's QoS is not known until a publisher shows up).
    """
    if offered:
        base = adapt_qos(offered)
    elif topic in GRAPH_TOPICS:
        base = GRAPH_TOPICS[topic].qos
    else:
        return None
    return TopicQos(
        reliable=base.reliable, transient_local=base.transient_local, depth=max(depth, base.depth)
    )


def fastdds_profile_xml(port_queue_capacity: int, localhost_range: bool) -> str:
    """A Fast DDS profile whose shared-memory transport has a deep receive queue.

    Fast DDS's SHM port holds 512 message descriptors by default: at 8 to 16 k messages/s that
    is 30 to 60 ms, and when the recorder's receive thread is descheduled that long on a busy
    machine, writers with keep_last 1 drop for good. With ROS_AUTOMATIC_DISCOVERY_RANGE
    LOCALHOST rmw_fastrtps adds its own SHM and UDP transports after these (so discovery stays
    on localhost); with other ranges this profile adds UDPv4 itself.
    """
    if port_queue_capacity < 1:
        raise ValueError(f'port_queue_capacity must be >= 1, got {port_queue_capacity}')
    udp = (
        ''
        if localhost_range
        else '    <transport_descriptor>\n'
        '      <transport_id>recorder_udp</transport_id>\n'
        '      <type>UDPv4</type>\n'
        '    </transport_descriptor>\n'
    )
    udp_ref = '' if localhost_range else '        <transport_id>recorder_udp</transport_id>\n'
    return (
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
        '  <transport_descriptors>\n'
        '    <transport_descriptor>\n'
        '      <transport_id>recorder_shm</transport_id>\n'
        '      <type>SHM</type>\n'
        f'      <port_queue_capacity>{port_queue_capacity}</port_queue_capacity>\n'
        '    </transport_descriptor>\n'
        f'{udp}'
        '  </transport_descriptors>\n'
        '  <participant profile_name="recorder" is_default_profile="true">\n'
        '    <rtps>\n'
        '      <userTransports>\n'
        '        <transport_id>recorder_shm</transport_id>\n'
        f'{udp_ref}'
        '      </userTransports>\n'
        '      <useBuiltinTransports>false</useBuiltinTransports>\n'
        '    </rtps>\n'
        '  </participant>\n'
        '</profiles>\n'
    )
