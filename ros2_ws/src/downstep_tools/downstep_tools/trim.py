"""Copy an MCAP bag without some topics (schemas, channels and CDR bytes kept as they are)."""

from __future__ import annotations

import argparse
from pathlib import Path
import re
import sys

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from downstep_tools.bags.recover import bag_problem


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog='scripts/trim_bag.py',
        description='Copy an MCAP bag leaving out the topics that match --exclude (e.g. the '
        '2 kHz ones, for a small sample bag); schemas, channel metadata, timestamps and the '
        'serialized messages are copied unchanged.',
    )
    p.add_argument('bag', type=Path)
    p.add_argument('output', type=Path)
    p.add_argument(
        '--exclude',
        default='^/(clock|cassie/state|cassie/torque_command.*|cassie/joint_states)$',
        help='regular expression on the topic name',
    )
    args = p.parse_args(argv)
    problem = bag_problem(args.bag)
    if problem:
        print(f'trim_bag: error: {problem}', file=sys.stderr)
        raise SystemExit(2)  # as argparse's errors
    if args.output.exists():
        p.error(f'{args.output} exists')
    try:
        rx = re.compile(args.exclude)
    except re.error as exc:
        p.error(f'--exclude {args.exclude!r} is not a regular expression: {exc}')
    schemas, channels = {}, {}
    with open(args.bag, 'rb') as f, open(args.output, 'wb') as g:
        reader = make_reader(f)
        w = Writer(g, compression=CompressionType.ZSTD)
        header = reader.get_header()
        w.start(profile=header.profile, library='trim_bag.py')
        for schema, channel, msg in reader.iter_messages(log_time_order=True):
            if rx.search(channel.topic):
                continue
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(
                    channel.topic,
                    channel.message_encoding,
                    schemas[schema.id],
                    dict(channel.metadata),
                )
            w.add_message(
                channels[channel.id], msg.log_time, msg.data, msg.publish_time, msg.sequence
            )
        w.finish()
    print(args.output)
    return 0


if __name__ == '__main__':
    sys.exit(main())
