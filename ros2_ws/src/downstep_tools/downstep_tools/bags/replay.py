"""What a replay publishes and when: the bag's channels and the pacing by log time (no ROS)."""

from collections.abc import Iterator
from dataclasses import dataclass
import math
import os

from mcap.reader import make_reader

from .graph_topics import GRAPH_TOPICS, TopicQos
from .recover import check_bag


@dataclass(frozen=True)
class BagChannel:
    """A topic of a bag, with the QoS to republish it with."""

    topic: str
    type_name: str
    qos: TopicQos
    count: int


def bag_channels(path: str | os.PathLike) -> list[BagChannel]:
    """The bag's topics (from its summary): type from the schema name, QoS from rosbag2's
    `offered_qos_profiles` metadata, else the graph's, else reliable depth 10."""
    check_bag(path)
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        raise ValueError(
            f'{path} has no summary section (not closed properly?): replay needs an indexed MCAP'
        )
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    channels = []
    for channel in sorted(summary.channels.values(), key=lambda c: c.topic):
        schema = summary.schemas.get(channel.schema_id)
        if schema is None or channel.message_encoding != 'cdr':
            continue
        qos = TopicQos.from_metadata(channel.metadata.get('offered_qos_profiles', ''))
        if qos is None:
            qos = GRAPH_TOPICS[channel.topic].qos if channel.topic in GRAPH_TOPICS else TopicQos()
        channels.append(BagChannel(channel.topic, schema.name, qos, counts.get(channel.id, 0)))
    return channels


def iter_bag_messages(
    path: str | os.PathLike, topics: list[str] | None = None
) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log_time_ns, CDR bytes) in log-time order."""
    with open(path, 'rb') as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
            yield channel.topic, message.log_time, message.data


@dataclass(frozen=True)
class Pacer:
    """Maps a bag's log time (the sim clock in the recorder's bags) to the wall time (monotonic)
    it is replayed at: t_wall = t_wall_start + (t_log - t_log_start) / rate, so rate 1 replays a
    run in its sim time whatever its real-time factor was; rate = inf: as fast as possible."""

    t_log_start_ns: int
    t_wall_start_s: float
    rate: float = 1.0

    def __post_init__(self):
        if not (self.rate > 0):  # also refuses NaN
            raise ValueError(f'rate must be > 0 (inf: as fast as possible), got {self.rate}')

    def wall_time_s(self, t_log_ns: int) -> float:
        if math.isinf(self.rate):
            return self.t_wall_start_s
        return self.t_wall_start_s + (t_log_ns - self.t_log_start_ns) * 1e-9 / self.rate
