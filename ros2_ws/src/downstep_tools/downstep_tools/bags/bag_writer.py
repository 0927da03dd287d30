"""MCAP bag writing of serialized ROS 2 messages (CDR as received), with per-topic counts."""

from dataclasses import dataclass, field
import json
import os
from pathlib import Path

from mcap.writer import CompressionType, Writer

from .graph_topics import TopicQos
from .schema import SCHEMA_ENCODING, MessageDefinitionSource, SchemaError, TypeName

PROFILE = 'ros2'
MESSAGE_ENCODING = 'cdr'
COMPRESSIONS = ('auto', 'zstd', 'lz4', 'none')
# The open chunk is written out (and the file flushed) once it spans this much log time (the sim
# clock) or holds chunk_size bytes: a recorder killed at any moment loses at most this span plus
# what it had not taken from DDS yet (see the downstep_tools README, "Crash safety").
CHUNK_SPAN_NS = 500_000_000
MESSAGE_RECORD_OVERHEAD = 31  # opcode, length, channel id, sequence, log and publish time [bytes]


def resolve_compression(name: str) -> CompressionType:
    """'auto' is zstd when the zstandard module is installed, else lz4."""
    if name not in COMPRESSIONS:
        raise ValueError(
            f'compression {name!r} not supported; accepted: {", ".join(COMPRESSIONS)}'
        )
    if name == 'auto':
        try:
            import zstandard  # noqa: F401
        except ImportError:
            return CompressionType.LZ4
        return CompressionType.ZSTD
    if name == 'zstd':
        try:
            import zstandard  # noqa: F401
        except ImportError as exc:
            raise ValueError('zstd compression needs the zstandard module; use lz4') from exc
    return {
        'zstd': CompressionType.ZSTD,
        'lz4': CompressionType.LZ4,
        'none': CompressionType.NONE,
    }[name]


def counts_path(bag_path: str | os.PathLike) -> Path:
    """Where the counts JSON of a bag goes: `<bag>.counts.json` beside it."""
    bag_path = Path(bag_path)
    return bag_path.with_name(bag_path.name + '.counts.json')


@dataclass
class ChannelInfo:
    """One recorded topic."""

    topic: str
    type_name: str
    channel_id: int
    type_hash: str = ''  # RIHS01 hash in the channel metadata; '' if unknown
    count: int = 0
    sequence_gaps: int = 0  # messages missing by the publisher's sequence numbers [-]
    head_missing: int = 0  # of them, before the first recorded one (its sequence number - 1) [-]
    last_sequence: int | None = None
    interleaved: bool = False  # sequence numbers went back: gaps cannot be told [-]
    first_log_time_ns: int | None = None
    last_log_time_ns: int | None = None


@dataclass
class BagSummary:
    """What a bag holds, as written to `<bag>.counts.json`."""

    bag: str
    counts: dict[str, int]
    types: dict[str, str]
    sequence_gaps: dict[str, int | None]
    head_missing: dict[str, int | None]
    total: int
    start_time_ns: int | None
    end_time_ns: int | None
    compression: str
    extra: dict = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=False)

    def to_dict(self) -> dict:
        return {
            'bag': self.bag,
            'counts': self.counts,
            'types': self.types,
            'sequence_gaps': self.sequence_gaps,
            'head_missing': self.head_missing,
            'total': self.total,
            'start_time_ns': self.start_time_ns,
            'end_time_ns': self.end_time_ns,
            'duration_s': (
                None
                if self.start_time_ns is None
                else (self.end_time_ns - self.start_time_ns) * 1e-9
            ),
            'compression': self.compression,
            **self.extra,
        }


class BagWriter:
    """Writes serialized messages to a chunked, indexed MCAP with `ros2msg` schemas.

    One schema per message type (the complete definition from `MessageDefinitionSource`), one
    channel per topic with rosbag2's metadata: `offered_qos_profiles` when the QoS is known and
    `topic_type_hash` (RIHS01, '' if the type has no installed type description).
    `write` takes the CDR bytes as received: nothing is decoded or re-encoded.

    Crash safety: the open chunk is written and the file flushed to the OS once the chunk spans
    `chunk_span_ns` of log time or holds `chunk_size` bytes, so the file always ends with whole
    chunks but for the one being written; `recover.recover_bag` rebuilds the summary of a bag
    whose writer died.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        compression: str = 'auto',
        chunk_size: int = 4 * 1024 * 1024,
        definitions: MessageDefinitionSource | None = None,
        chunk_span_ns: int = CHUNK_SPAN_NS,
    ):
        if chunk_size < 1024:
            raise ValueError(f'chunk_size must be >= 1024 bytes, got {chunk_size}')
        if chunk_span_ns <= 0:
            raise ValueError(f'chunk_span_ns must be > 0, got {chunk_span_ns}')
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._compression = resolve_compression(compression)
        self._definitions = definitions or MessageDefinitionSource()
        self._file = open(self.path, 'wb', buffering=1024 * 1024)  # noqa: SIM115
        # The chunks are closed here (`_chunk_full`), not by the mcap writer's own size rule.
        self._writer = Writer(
            self._file, chunk_size=2**62, compression=self._compression, enable_crcs=True
        )
        self._chunk_size = chunk_size
        self._chunk_span_ns = chunk_span_ns
        self._chunk_bytes = 0  # message bytes in the open chunk
        self._chunk_t0_ns: int | None = None  # the open chunk's first log time
        from mcap import __version__ as mcap_version

        self._writer.start(profile=PROFILE, library=f'downstep_tools (mcap {mcap_version})')
        self._file.flush()  # a bag killed before its first chunk still says what it is
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, ChannelInfo] = {}
        self._by_id: dict[int, ChannelInfo] = {}
        self._closed = False

    @property
    def compression(self) -> str:
        return self._compression.name.lower()

    def has_topic(self, topic: str) -> bool:
        return topic in self._channels

    def type_hash(self, topic: str) -> str:
        """The type hash recorded for a topic ('' if unknown)."""
        return self._channels[topic].type_hash

    def add_topic(
        self,
        topic: str,
        type_name: str,
        qos: TopicQos | None = None,
        type_hash: str | None = None,
    ) -> int:
        """Register a topic (once) and return its channel id. The schema text is resolved now;
        the type hash too, from the installed type description, unless `type_hash` is given."""
        if topic in self._channels:
            info = self._channels[topic]
            if TypeName.parse(type_name).full != info.type_name:
                raise ValueError(
                    f'topic {topic} already recorded as {info.type_name}, not {type_name}'
                )
            return info.channel_id
        full = TypeName.parse(type_name).full
        if full not in self._schema_ids:
            text = self._definitions.full_text(full)
            self._schema_ids[full] = self._writer.register_schema(
                name=full, encoding=SCHEMA_ENCODING, data=text.encode()
            )
            self._chunk_bytes += len(text)  # the schema record goes into the open chunk
        if type_hash is None:
            try:
                type_hash = self._definitions.type_hash(full)
            except SchemaError:
                type_hash = ''  # as rosbag2 writes an unknown hash
        metadata = {'offered_qos_profiles': qos.to_metadata()} if qos is not None else {}
        metadata['topic_type_hash'] = type_hash
        channel_id = self._writer.register_channel(
            topic=topic,
            message_encoding=MESSAGE_ENCODING,
            schema_id=self._schema_ids[full],
            metadata=metadata,
        )
        info = ChannelInfo(topic=topic, type_name=full, channel_id=channel_id, type_hash=type_hash)
        self._channels[topic] = info
        self._by_id[channel_id] = info
        return channel_id

    def copy_channel(
        self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes, metadata
    ) -> int:
        """Register a topic with the schema and channel metadata of another bag, unchanged (bag
        recovery); returns its channel id."""
        if topic in self._channels:
            return self._channels[topic].channel_id
        key = f'{schema_encoding}:{schema_name}:{hash(schema_data)}'
        if key not in self._schema_ids:
            self._schema_ids[key] = self._writer.register_schema(
                name=schema_name, encoding=schema_encoding, data=schema_data
            )
            self._chunk_bytes += len(schema_data)
        channel_id = self._writer.register_channel(
            topic=topic,
            message_encoding=MESSAGE_ENCODING,
            schema_id=self._schema_ids[key],
            metadata=dict(metadata),
        )
        info = ChannelInfo(
            topic=topic,
            type_name=schema_name,
            channel_id=channel_id,
            type_hash=dict(metadata).get('topic_type_hash', ''),
        )
        self._channels[topic] = info
        self._by_id[channel_id] = info
        return channel_id

    def write(
        self,
        channel_id: int,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int | None = None,
    ) -> None:
        """Append one serialized message at `log_time_ns` (the recorder's: the sim clock at
        receipt, see log_clock.LogClock) [ns]; `publish_time_ns` defaults to it.

        `sequence` is the publisher's sequence number if known (else the channel's count):
        increments above one are counted as gaps. Once a sequence number goes back (several
        publishers on the topic), the topic's gaps are unknown (None).
        """
        info = self._by_id[channel_id]
        if sequence is None:
            sequence = info.count
        elif info.last_sequence is None:
            # publishers number their messages from 1: a later first one means a missing head
            info.head_missing = max(0, sequence - 1)
            info.sequence_gaps += info.head_missing
        else:
            if sequence <= info.last_sequence:  # several publishers (or one restarted)
                info.interleaved = True
            elif sequence > info.last_sequence + 1:
                info.sequence_gaps += sequence - info.last_sequence - 1
        info.last_sequence = sequence
        self._writer.add_message(
            channel_id=channel_id,
            log_time=log_time_ns,
            data=data,
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=sequence & 0xFFFFFFFF,
        )
        info.count += 1
        if info.first_log_time_ns is None:
            info.first_log_time_ns = log_time_ns
        info.last_log_time_ns = log_time_ns
        if self._chunk_t0_ns is None:
            self._chunk_t0_ns = log_time_ns
        self._chunk_bytes += len(data) + MESSAGE_RECORD_OVERHEAD
        if (
            self._chunk_bytes >= self._chunk_size
            or log_time_ns - self._chunk_t0_ns >= self._chunk_span_ns
        ):
            self.flush()

    def flush(self) -> None:
        """Write the open chunk (with its message indexes) and flush the file to the OS."""
        self._writer.flush()
        self._chunk_bytes = 0
        self._chunk_t0_ns = None

    def counts(self) -> dict[str, int]:
        return {topic: info.count for topic, info in sorted(self._channels.items())}

    def total(self) -> int:
        return sum(info.count for info in self._by_id.values())

    def sequence_gaps(self) -> dict[str, int | None]:
        """Messages missing per topic by the publisher's sequence numbers, the head (those
        before the first recorded one) included; None when several publishers interleave."""
        return {
            topic: None if info.interleaved else info.sequence_gaps
            for topic, info in sorted(self._channels.items())
        }

    def head_missing(self) -> dict[str, int | None]:
        """Of the gaps, the messages before the first recorded one per topic."""
        return {
            topic: None if info.interleaved else info.head_missing
            for topic, info in sorted(self._channels.items())
        }

    def summary(self, **extra) -> BagSummary:
        firsts = [i.first_log_time_ns for i in self._channels.values() if i.count]
        lasts = [i.last_log_time_ns for i in self._channels.values() if i.count]
        return BagSummary(
            bag=str(self.path),
            counts=self.counts(),
            types={t: i.type_name for t, i in sorted(self._channels.items())},
            sequence_gaps=self.sequence_gaps(),
            head_missing=self.head_missing(),
            total=sum(i.count for i in self._channels.values()),
            start_time_ns=min(firsts) if firsts else None,
            end_time_ns=max(lasts) if lasts else None,
            compression=self.compression,
            extra=extra,
        )

    def close(self, **extra) -> BagSummary:
        """Finish the MCAP (summary, indices, footer), close it, write `<bag>.counts.json`."""
        summary = self.summary(**extra)
        if self._closed:
            return summary
        self._closed = True
        self._writer.finish()
        self._file.close()
        tmp = counts_path(self.path).with_suffix('.tmp')
        tmp.write_text(summary.to_json() + '\n')
        tmp.replace(counts_path(self.path))
        return summary
