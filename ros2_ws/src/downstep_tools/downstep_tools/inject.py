"""Publish one DownstepEvent into a running graph, checked before it is sent.

The values are checked by `DownstepRequest`, then by the bridge's own terrain rules
(`terrain_check.bridge_refusal`); `--run` finds the domain of a running run from its run file
(`<bag stem>-run.json`, written by run.py) and publishes there.
"""

import argparse
import json
import os
from pathlib import Path
import sys
import time

from downstep_tools import domains, terrain_check
from downstep_tools.bags.downstep_request import (
    KINDS,
    MAX_HEIGHT_M,
    DownstepRequest,
    DownstepRequestError,
)

DESCRIPTION = f"""\
Publish one downstep_msgs/DownstepEvent on /downstep/inject (reliable, keep_last 10), the path
the run script uses; the bridge validates it and shapes the terrain. Values are checked before
anything is sent: kind one of {', '.join(KINDS)}; 0 < height <= {MAX_HEIGHT_M} m (positive =
down); length > 0 m or inf (a curb), default one step; x-start a finite world x, default
automatic placement; then the bridge's own rules (its installed bridge.yaml's terrain: e.g. a
finite length of at least min_length_m). Publishes on $ROS_DOMAIN_ID, or with --run on the
domain of that running run. Waits up to --timeout s for a subscriber (with --run: for the run's
bridge_node; exit 3 if none), then for the delivery to be acknowledged (exit 4 if not)."""


BRIDGE_NODE = 'bridge_node'  # the node a run's /downstep/inject is for


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog='inject_downstep.py',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument('--kind', required=True, help=f'{" or ".join(KINDS)}')
    parser.add_argument(
        '--height',
        type=float,
        required=True,
        metavar='H',
        help='depth of the downstep [m], positive = down',
    )
    parser.add_argument(
        '--length',
        type=float,
        default=None,
        metavar='L',
        help='length of the lowered section [m]; inf = a curb',
    )
    parser.add_argument(
        '--x-start',
        type=float,
        default=None,
        metavar='X',
        help='world x where the lowered section begins [m]',
    )
    parser.add_argument('--topic', default='/downstep/inject')
    parser.add_argument(
        '--run',
        type=Path,
        default=None,
        metavar='DIR',
        help="a running run of scripts/run_downstep.sh: its folder (the bag's), its bag or its "
        '<bag stem>-run.json; publish on its ROS_DOMAIN_ID',
    )
    parser.add_argument(
        '--timeout',
        type=float,
        default=10.0,
        metavar='S',
        help='how long to wait for a subscriber, and for the acknowledgement',
    )
    args = parser.parse_args(argv)
    try:
        args.request = DownstepRequest(args.kind, args.height, args.length, args.x_start)
    except DownstepRequestError as exc:
        parser.error(f'refused, nothing sent: {exc}')
    why = terrain_check.bridge_refusal(args.kind, args.height, args.length)
    if why:
        parser.error(f'refused, nothing sent: the bridge would reject it: {why}')
    if not args.timeout > 0:
        parser.error(f'--timeout must be > 0 s, got {args.timeout}')
    args.domain_id = None
    if args.run is not None:
        try:
            args.run_file, args.domain_id = running_run(args.run)
        except ValueError as exc:
            parser.error(f'--run {args.run}: {exc}; nothing sent')
    return args


def running_run(where: Path) -> tuple[Path, int]:
    """The run file and ROS_DOMAIN_ID of the one running run at `where` (a run folder, a bag
    or a run file); ValueError says why there is none."""
    if where.suffix == '.json':
        files = [where]
    elif where.suffix == '.mcap':
        files = [where.with_name(f'{where.stem}-run.json')]
    elif where.is_dir():
        files = sorted(where.glob('*-run.json'))
    else:
        raise ValueError('no such run folder')
    if not files or not any(f.exists() for f in files):
        raise ValueError('no run file (<bag stem>-run.json) there')
    live, ended = [], []
    for f in files:
        try:
            record = json.loads(f.read_text())
            domain_id = int(record['domain_id'])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f'unreadable run file {f}: {exc}') from None
        holder = domains.run_domain_holder(domain_id)
        if holder and Path(holder.get('run_file', '')).resolve() == f.resolve():
            live.append((f, domain_id))
        else:
            ended.append(f.name)
    if not live:
        raise ValueError(f'the run has ended ({", ".join(ended)}: its domain is not held)')
    if len(live) > 1:
        raise ValueError(
            f'{len(live)} running runs there ({", ".join(f.name for f, _ in live)}): pass the '
            'run file'
        )
    return live[0]


def main(argv=None) -> int:
    args = parse_args(argv)
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from downstep_tools.bags.conversions import downstep_event_message

    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # as run.py's nodes
        print(
            f'inject_downstep: the run of {args.run_file} is on ROS_DOMAIN_ID {args.domain_id}',
            flush=True,
        )
    rclpy.init(domain_id=args.domain_id)
    node = rclpy.create_node('inject_downstep')
    try:
        from downstep_msgs.msg import DownstepEvent

        publisher = node.create_publisher(
            DownstepEvent, args.topic, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )
        deadline = time.monotonic() + args.timeout

        # With --run, wait for the bridge itself: the run's recorder subscribes first.
        def ready() -> bool:
            if args.domain_id is None:
                return publisher.get_subscription_count() > 0
            infos = node.get_subscriptions_info_by_topic(args.topic)
            return any(info.node_name == BRIDGE_NODE for info in infos)

        while not ready():
            if time.monotonic() > deadline:
                whom = 'subscriber' if args.domain_id is None else BRIDGE_NODE
                print(
                    f'inject_downstep: no {whom} on {args.topic} after {args.timeout} s '
                    '(is the bridge running, on the same ROS_DOMAIN_ID?); nothing sent',
                    file=sys.stderr,
                    flush=True,
                )
                return 3
            time.sleep(0.01)
        subscribers = publisher.get_subscription_count()
        publisher.publish(downstep_event_message(args.request))
        if not publisher.wait_for_all_acked(Duration(seconds=args.timeout)):
            print(
                f'inject_downstep: sent, but not acknowledged within {args.timeout} s',
                file=sys.stderr,
                flush=True,
            )
            return 4
        print(
            f'inject_downstep: sent a {args.request.describe()} on {args.topic} '
            f'({subscribers} subscriber{"s" if subscribers != 1 else ""})',
            flush=True,
        )
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
