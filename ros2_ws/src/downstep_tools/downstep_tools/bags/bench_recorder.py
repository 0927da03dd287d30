"""Recorder throughput: synthetic graph traffic into record_bag.py; lost messages and CPU cost.

    source scripts/env.sh
    python -m downstep_tools.bags.bench_recorder --rate 2000 --ticks 20000 [--publishers 2]

Each publisher (tests/integration/nodes/graph_publisher.py) sends /clock, /cassie/state,
/cassie/torque_command and /controller/status every tick plus the low-rate topics. Prints the
achieved rate, the messages missing from the bag per topic and the recorder's CPU time per
message (from /proc, user + system, all its threads) while the publishers ran.
"""

import argparse
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from downstep_tools.paths import REPO_ROOT as ROOT

RECORD = ROOT / 'scripts' / 'record_bag.py'
PUBLISHER = ROOT / 'tests' / 'integration' / 'nodes' / 'graph_publisher.py'


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument('--rate', type=float, default=2000.0, help='ticks per second [Hz]')
    parser.add_argument('--ticks', type=int, default=20000)
    parser.add_argument('--publishers', type=int, default=1)
    parser.add_argument('--domain', type=int, default=97, help='ROS_DOMAIN_ID of the run')
    parser.add_argument(
        '--settle',
        type=float,
        default=1.0,
        help='pause of the publishers between matching and the first tick [s]',
    )
    parser.add_argument('--keep', action='store_true', help='keep the bag and logs')
    parser.add_argument('recorder_args', nargs='*', help='extra record_bag.py arguments')
    args = parser.parse_args()

    work = Path(tempfile.mkdtemp(prefix='bench_recorder_'))
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(args.domain),
        ROS_LOG_DIR=str(work / 'log'),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
    )
    bag = work / 'bench.mcap'
    ready = work / 'ready'
    rec_log = open(work / 'recorder.log', 'wb')  # noqa: SIM115
    recorder = subprocess.Popen(
        [sys.executable, RECORD, '--all', '-o', bag, '--ready-file', ready, *args.recorder_args],
        env=env,
        stdout=rec_log,
        stderr=subprocess.STDOUT,
    )
    while not ready.exists():
        if recorder.poll() is not None:
            print((work / 'recorder.log').read_text(), file=sys.stderr)
            return 1
        time.sleep(0.05)
    reports = [work / f'sent{i}.json' for i in range(args.publishers)]
    publishers = [
        subprocess.Popen(
            [
                sys.executable,
                PUBLISHER,
                '--rate',
                str(args.rate),
                '--ticks',
                str(args.ticks),
                '--settle',
                str(args.settle),
                '--report',
                report,
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for report in reports
    ]
    for pub in publishers:  # each prints a line on stderr when it starts publishing
        pub.stderr.readline()
    cpu0, t0 = cpu_seconds(recorder.pid), time.monotonic()
    for pub in publishers:
        pub.wait()
    cpu1, t1 = cpu_seconds(recorder.pid), time.monotonic()
    recorder.send_signal(signal.SIGINT)
    recorder.wait(30)
    sent = [json.loads(r.read_text()) for r in reports]
    counts = json.loads(bag.with_name(bag.name + '.counts.json').read_text())['counts']
    total_sent = {t: sum(s['sent'][t] for s in sent) for t in sent[0]['sent']}
    lost = {t: n - counts.get(t, 0) for t, n in total_sent.items() if n != counts.get(t, 0)}
    n = sum(total_sent.values())
    t_publish = max(s['publish_wall_s'] for s in sent)  # t1 - t0 adds the acks and exits
    print(
        json.dumps(
            {
                'publishers': args.publishers,
                'rate_hz': args.rate,
                'achieved_rate_hz': [s['achieved_rate_hz'] for s in sent],
                'messages_sent': n,
                'messages_per_s': round(n / t_publish),
                'lost': lost,
                'recorder_cpu_s': round(cpu1 - cpu0, 2),
                'recorder_core_fraction': round((cpu1 - cpu0) / t_publish, 2),
                'recorder_us_per_message': round(1e6 * (cpu1 - cpu0) / n, 1),
                'measured_wall_s': round(t1 - t0, 2),
            }
        )
    )
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    else:
        print(f'bag and logs in {work}')
    return 0 if not lost else 2


if __name__ == '__main__':
    sys.exit(main())
