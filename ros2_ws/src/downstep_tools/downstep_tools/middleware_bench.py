"""The middleware bench: what one 2 kHz message costs in rclpy over Fast DDS on this machine.

A publisher process publishes a serialized /cassie/state-sized payload (or a /clock payload) at
--rate-hz for --duration s to 0..N reader processes (raw subscriptions in an EventsExecutor
spin_once loop, as the graph's nodes). It reports, for each transport and reader count, the
wall time of one `publish()` call (median, p99), the publisher's process CPU per message
(all its threads: rclpy and Fast DDS) and each reader's process CPU per received message.

These are the floors under the graph's real-time factor: every tick the graph moves /clock and
/cassie/state (bridge -> controller, recorder), /cassie/torque_command (controller -> bridge,
recorder) and /controller/status (controller -> recorder); bench_loop prints what the whole
graph achieves.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import tempfile
import time

from downstep_tools.testing import lease_domain_id

TRANSPORTS = {'default': None, 'shm': 'SHM', 'udp': 'UDPv4'}  # FASTDDS_BUILTIN_TRANSPORTS
PAYLOADS = ('state', 'clock')
DESCRIPTION = __doc__


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog='scripts/bench_middleware.py',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument('--readers', type=int, nargs='+', default=[0, 1, 2], help='reader counts')
    p.add_argument(
        '--transports', nargs='+', choices=sorted(TRANSPORTS), default=['default', 'shm']
    )
    p.add_argument('--payloads', nargs='+', choices=PAYLOADS, default=['state'])
    p.add_argument('--rate-hz', type=float, default=2000.0, help='publish rate [Hz]')
    p.add_argument('--duration', type=float, default=4.0, help='publishing time per run [s]')
    p.add_argument('--json', type=Path, default=None, help='also write the results here')
    p.add_argument('--reader', type=Path, default=None, help=argparse.SUPPRESS)  # internal
    p.add_argument('--publisher', type=Path, default=None, help=argparse.SUPPRESS)  # internal
    p.add_argument('--payload', choices=PAYLOADS, default='state', help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.rate_hz <= 0 or args.duration <= 0 or min(args.readers) < 0:
        p.error('--rate-hz and --duration must be > 0, --readers >= 0')
    return args


def _payload(kind: str) -> bytes:
    """Serialized bytes of the kind's size (Cassie's /cassie/state: nq 35, nv 32)."""
    from downstep_common import cdr

    if kind == 'clock':
        return cdr.StateWriter(0.0005, 35, 32).clock_bytes(12345)
    size = cdr.state_layout(len(cdr.FRAME_ID) + 1, 35, 32).size
    return cdr.ENCAPSULATION + bytes(size - len(cdr.ENCAPSULATION))


def _msg_class(kind: str):
    if kind == 'clock':
        from rosgraph_msgs.msg import Clock

        return Clock
    from downstep_msgs.msg import CassieState

    return CassieState


def run_reader(out: Path, kind: str) -> int:
    """A reader process: count raw messages until SIGINT/SIGTERM, then write its books."""
    from downstep_common.ros import qos
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = {'now': False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('bench_reader')
    books = {'received': 0, 'cpu0': None}

    def on_msg(_raw: bytes) -> None:
        if books['cpu0'] is None:
            books['cpu0'] = time.process_time()
        books['received'] += 1

    node.create_subscription(_msg_class(kind), '/bench', on_msg, qos(10), raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    while not stop['now']:
        executor.spin_once(timeout_sec=0.05)
    cpu = time.process_time() - (books['cpu0'] or time.process_time())
    out.write_text(json.dumps({'received': books['received'], 'cpu_s': cpu}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run_config(transport: str, n_readers: int, kind: str, args, work: Path, domain: int) -> dict:
    """Publish to n_readers reader processes; the books of publisher and readers."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    if TRANSPORTS[transport] is not None:
        env['FASTDDS_BUILTIN_TRANSPORTS'] = TRANSPORTS[transport]
    else:
        env.pop('FASTDDS_BUILTIN_TRANSPORTS', None)
    outs = [work / f'{transport}-{kind}-{n_readers}-{i}.json' for i in range(n_readers)]
    readers = [
        subprocess.Popen(
            [sys.executable, '-m', __name__, '--reader', str(o), '--payload', kind], env=env
        )
        for o in outs
    ]
    # the publisher runs in a child too, so that each configuration has its own environment
    pub_out = work / f'{transport}-{kind}-{n_readers}-pub.json'
    cmd = [
        *(sys.executable, '-m', __name__, '--publisher', str(pub_out), '--payload', kind),
        *('--readers', str(n_readers), '--rate-hz', str(args.rate_hz)),
        *('--duration', str(args.duration)),
    ]
    rc = subprocess.run(cmd, env=env, timeout=60 + args.duration).returncode
    for r in readers:
        r.send_signal(signal.SIGINT)
    for r in readers:
        try:
            r.wait(timeout=10)
        except subprocess.TimeoutExpired:
            r.kill()
    if rc != 0 or not pub_out.exists():
        raise RuntimeError(f'publisher of {transport}/{kind}/{n_readers} readers failed ({rc})')
    pub = json.loads(pub_out.read_text())
    reads = [json.loads(o.read_text()) for o in outs if o.exists()]
    per_reader = [r['cpu_s'] / r['received'] * 1e6 for r in reads if r['received']]
    delivered = [r['received'] / pub['published'] for r in reads]
    return {
        'transport': transport,
        'payload': kind,
        'readers': n_readers,
        'payload_bytes': pub['bytes'],
        'publish_median_us': pub['publish_median_us'],
        'publish_p99_us': pub['publish_p99_us'],
        'publisher_cpu_per_msg_us': pub['cpu_per_msg_us'],
        'reader_cpu_per_msg_us': statistics.fmean(per_reader) if per_reader else None,
        'delivered_min': min(delivered) if delivered else None,
    }


def publish(out: Path, kind: str, n_readers: int, rate_hz: float, duration_s: float) -> int:
    """The publisher process: wait for the readers, publish at rate_hz, write the books."""
    from downstep_common.ros import qos
    import rclpy

    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    raw = _payload(kind)
    pub = node.create_publisher(_msg_class(kind), '/bench', qos(10))
    t_end = time.monotonic() + 30.0
    while pub.get_subscription_count() < n_readers:
        if time.monotonic() > t_end:
            print(f'only {pub.get_subscription_count()} of {n_readers} readers matched')
            return 1
        time.sleep(0.05)
    time.sleep(0.5)  # let the readers' matching complete
    n = round(rate_hz * duration_s)
    period = 1.0 / rate_hz
    times = [0.0] * n
    cpu0 = time.process_time()
    t_next = time.perf_counter()
    for i in range(n):
        t0 = time.perf_counter()
        pub.publish(raw)
        times[i] = time.perf_counter() - t0
        t_next += period
        wait = t_next - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
    cpu = time.process_time() - cpu0  # all threads: the loop, rclpy and Fast DDS
    times.sort()
    Path(out).write_text(
        json.dumps(
            {
                'published': n,
                'bytes': len(raw),
                'publish_median_us': times[n // 2] * 1e6,
                'publish_p99_us': times[int(0.99 * n)] * 1e6,
                'cpu_per_msg_us': cpu / n * 1e6,
            }
        )
    )
    time.sleep(0.3)  # let reliable delivery finish before the readers are stopped
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def table(results: list[dict]) -> str:
    head = (
        f'{"transport":10s} {"payload":8s} {"readers":>7s} {"bytes":>6s} '
        f'{"publish median":>14s} {"p99":>6s} {"pub CPU/msg":>11s} {"reader CPU/msg":>14s} '
        f'{"delivered":>9s}'
    )
    rows = [head, '-' * len(head)]
    for r in results:
        reader = r['reader_cpu_per_msg_us']
        delivered = r['delivered_min']
        rows.append(
            f'{r["transport"]:10s} {r["payload"]:8s} {r["readers"]:7d} {r["payload_bytes"]:6d} '
            f'{r["publish_median_us"]:14.0f} {r["publish_p99_us"]:6.0f} '
            f'{r["publisher_cpu_per_msg_us"]:11.0f} '
            f'{"-" if reader is None else f"{reader:.0f}":>14s} '
            f'{"-" if delivered is None else f"{100 * delivered:.1f} %":>9s}'
        )
    return '\n'.join(rows)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.reader is not None:
        return run_reader(args.reader, args.payload)
    if args.publisher is not None:
        return publish(args.publisher, args.payload, args.readers[0], args.rate_hz, args.duration)
    results = []
    with tempfile.TemporaryDirectory(prefix='bench_middleware_') as tmp:
        load0 = os.getloadavg()[0]
        for kind in args.payloads:
            for n in args.readers:
                for transport in args.transports:
                    print(
                        f'[bench_middleware] {transport}, {kind}, {n} reader(s) ...',
                        file=sys.stderr,
                        flush=True,
                    )
                    lease = lease_domain_id()  # a domain of its own (no other run's traffic)
                    try:
                        results.append(
                            run_config(transport, n, kind, args, Path(tmp), lease.domain_id)
                        )
                    finally:
                        lease.release()
        load1 = os.getloadavg()[0]
    print(
        f'\nrclpy publish of a serialized message at {args.rate_hz:.0f} Hz for {args.duration} s; '
        f'load average {load0:.2f} -> {load1:.2f} on {os.cpu_count()} cores (CPU per message '
        'in us: publisher process incl. its Fast DDS threads, each reader process)'
    )
    print(table(results))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
