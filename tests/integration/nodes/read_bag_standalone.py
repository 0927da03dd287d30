"""Read an MCAP bag with the mcap reader and the mcap_ros2 decoder only (no ROS, no project code).

Prints a JSON summary: per topic the schema, the count and the key of every message (the header
stamp, or the clock of rosgraph_msgs/Clock, in ns), plus the file's structure. Run it in an
environment without the workspace to show the schemas in the bag suffice.
"""

import json
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def key_of(message) -> int | None:
    stamp = getattr(getattr(message, 'header', None), 'stamp', None)
    for name in ('stamp', 'clock'):
        if stamp is None:
            stamp = getattr(message, name, None)
    return None if stamp is None else stamp.sec * 1_000_000_000 + stamp.nanosec


def main(path: str) -> int:
    out = {'topics': {}, 'workspace_importable': True}
    try:
        import downstep_msgs  # noqa: F401
    except ImportError:
        out['workspace_importable'] = False
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        out['profile'] = header.profile
        out['has_summary'] = summary is not None
        if summary is not None:
            out['chunks'] = len(summary.chunk_indexes)
            out['compressions'] = sorted({c.compression for c in summary.chunk_indexes})
            out['indexed_chunks'] = sum(
                1 for c in summary.chunk_indexes if c.message_index_offsets
            )
            out['statistics_message_count'] = summary.statistics.message_count
            for channel in summary.channels.values():
                schema = summary.schemas[channel.schema_id]
                out['topics'][channel.topic] = {
                    'schema': schema.name,
                    'schema_encoding': schema.encoding,
                    'message_encoding': channel.message_encoding,
                    'qos_metadata': 'offered_qos_profiles' in channel.metadata,
                    'type_hash': channel.metadata.get('topic_type_hash'),
                    'count': 0,
                    'keys': [],
                    'log_times': [],
                    'publish_times': [],
                }
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
            log_time_order=False
        ):
            entry = out['topics'][channel.topic]
            entry['count'] += 1
            entry['keys'].append(key_of(decoded))
            entry['log_times'].append(message.log_time)
            entry['publish_times'].append(message.publish_time)
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
