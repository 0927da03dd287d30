"""Echo every downstep_msgs type: <input>/<Type> -> <output>/<Type>, decoded and re-encoded."""

import argparse
from pathlib import Path
import sys

from ament_index_python.packages import get_package_share_directory
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy


def message_types(package: str = 'downstep_msgs') -> list[str]:
    """Every message type a package installs (its share/<pkg>/msg/*.msg)."""
    share = Path(get_package_share_directory(package)) / 'msg'
    return sorted(p.stem for p in share.glob('*.msg'))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--input', default='/roundtrip', help='input topic prefix')
    parser.add_argument('--output', default='/roundtrip_echo', help='output topic prefix')
    parser.add_argument('--package', default='downstep_msgs')
    args = parser.parse_args()

    rclpy.init()
    node = rclpy.create_node('echo_' + args.output.strip('/').replace('/', '_'))
    module = __import__(f'{args.package}.msg', fromlist=['msg'])
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    keep = []
    for name in message_types(args.package):
        cls = getattr(module, name)
        pub = node.create_publisher(cls, f'{args.output}/{name}', qos)
        keep.append(node.create_subscription(cls, f'{args.input}/{name}', pub.publish, qos))
        node.get_logger().info(f'echo {args.input}/{name} -> {args.output}/{name}')
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
