"""Publish one DownstepEvent into a running graph, checked before it is sent."""

import argparse
import sys
import time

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
automatic placement. Waits up to --timeout s for a subscriber (exit 3 if none), then for the
delivery to be acknowledged (exit 4 if not)."""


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
    if not args.timeout > 0:
        parser.error(f'--timeout must be > 0 s, got {args.timeout}')
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from downstep_tools.bags.conversions import downstep_event_message

    rclpy.init()
    node = rclpy.create_node('inject_downstep')
    try:
        from downstep_msgs.msg import DownstepEvent

        publisher = node.create_publisher(
            DownstepEvent, args.topic, QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        )
        deadline = time.monotonic() + args.timeout
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                print(
                    f'inject_downstep: no subscriber on {args.topic} after {args.timeout} s '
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
