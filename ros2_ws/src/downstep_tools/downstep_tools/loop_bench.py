"""The loop bench: real-time factor of the lockstep graph, separate processes against composed;
and realtime mode's deadline books (on-time fraction, missed ticks, worst lateness)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import time

from downstep_tools import graph
from downstep_tools.launch import REPO_ROOT, ProcessGroup

CONFIGS = {  # name: (composed, command_latency_ticks; None = realtime mode)
    'separate-strict': (False, 0),
    'separate-pipelined': (False, 1),
    'composed-strict': (True, 0),
    'composed-pipelined': (True, 1),
    'separate-realtime': (False, None),
    'composed-realtime': (True, None),
}
LOCKSTEP_CONFIGS = [name for name, (_, latency) in CONFIGS.items() if latency is not None]
DESCRIPTION = """\
Closed-loop real-time factor of the lockstep graph: separate processes vs composed, strict vs
pipelined lockstep (command_latency_ticks 0 / 1), side by side in one run.

Each configuration runs the real bridge, planner and controller (the real TaskSpaceController,
standing by default) for --duration s of sim time; the bridge stops itself there
(max_sim_time_s) and writes its statistics (stats_path): stepped ticks over the wall time from
the first command (the RTF), and the wall time per tick (median, p99). The controller's own
callback time (median, p99) comes from its log. Configurations are interleaved over --repeats,
so that they share the machine's load; the load average is printed. Before the graph runs, the
TSC's per-tick time split (dynamics, assembly, OSQP; scripts/bench_tsc.py, one process) is
measured in the same run (--no-tsc-split to skip it). Needs `source scripts/env.sh`.

The realtime configurations (not run by default) step on the wall clock at 2 kHz and report
the bridge's deadline books: the fraction of ticks on time (the command answering state k
applied by the step of tick k, before tick k + 1's deadline), the missed ticks and the worst
lateness. The realtime benchmark, 60 s walking with the recorder on:

  scripts/bench_loop.py --configs separate-realtime --walk 0.5 --duration 60 --record \
      --no-tsc-split
"""
ON_TIME_TARGET = 0.999  # the realtime benchmark's target on-time fraction [-]
_CALLBACK = re.compile(r'callback median (\d+) us, p99 (\d+) us')


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog='scripts/bench_loop.py',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument('--duration', type=float, default=3.0, help='sim seconds per run [s]')
    p.add_argument('--repeats', type=int, default=1, help='runs of every configuration')
    p.add_argument(
        '--configs',
        nargs='+',
        choices=sorted(CONFIGS),
        default=LOCKSTEP_CONFIGS,
        help='configurations to run (default: the four lockstep ones)',
    )
    p.add_argument(
        '--no-wait-for-planner',
        action='store_true',
        help='lockstep without waiting for the planner (bridge wait_for_planner false: not '
        'reproducible; to measure what the wait costs)',
    )
    p.add_argument(
        '--record',
        action='store_true',
        help='run the recorder (all topics, as run_downstep.sh does) beside the graph',
    )
    p.add_argument(
        '--walk',
        type=float,
        default=None,
        metavar='SPEED',
        help='walk at SPEED m/s from t = 1.5 s instead of standing',
    )
    p.add_argument('--release-after', type=float, default=0.5, help='pelvis hold [s]')
    p.add_argument('--timeout', type=float, default=600.0, help='wall limit per run [s]')
    p.add_argument('--json', type=Path, default=None, help='also write the results here')
    p.add_argument(
        '--no-tsc-split', action='store_true', help='skip the TSC time split before the runs'
    )
    args = p.parse_args(argv)
    if not args.duration > 0 or args.repeats < 1:
        p.error('--duration must be > 0 and --repeats >= 1')
    return args


def node_params(args, stats: Path, latency: int | None) -> dict:
    """The nodes' parameters of one run; `latency` None = realtime mode."""
    walk = args.walk is not None
    return {
        'bridge_node': {
            **graph.RUN_PARAMS['bridge_node'],
            **({'wait_for_planner': False} if args.no_wait_for_planner else {}),
            'mode': 'lockstep' if latency is not None else 'realtime',
            'command_latency_ticks': latency or 0,
            'release_after_s': args.release_after,
            'max_sim_time_s': args.duration,
            'stats_path': str(stats),
        },
        'planner_node': {
            'use_sim_time': True,
            'vx_mps': args.walk if walk else 0.0,
            't_walk_start_s': 1.5 if walk else 1e9,
        },
        'controller_node': dict(graph.RUN_PARAMS['controller_node']),  # as run_downstep.sh
    }


def run_one(name: str, composed: bool, latency: int | None, args, work: Path, domain: int) -> dict:
    run_dir = work / f'{name}-{domain}'
    stats = run_dir / 'bridge_stats.json'
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(run_dir / 'ros'),
        PYTHONUNBUFFERED='1',
    )
    group = ProcessGroup(log_dir=run_dir, env=env)
    params = node_params(args, stats, latency)
    try:
        if args.record:
            group.start(
                'recorder',
                [
                    sys.executable,
                    '-m',
                    'downstep_tools.bags.recorder_node',
                    '--all',
                    '--output',
                    run_dir / 'bench.mcap',
                ],
            )
            time.sleep(1.0)  # the recorder discovers topics as they appear
        if composed:
            main = group.start('composed', graph.composed_command(params))
            logs = {'controller': main}
        else:  # subscribers first, so the bridge's first states find them
            group.start('planner', graph.node_command('planner_node', params['planner_node']))
            controller = group.start(
                'controller', graph.node_command('controller_node', params['controller_node'])
            )
            main = group.start('bridge', graph.node_command('bridge_node', params['bridge_node']))
            logs = {'controller': controller}
        deadline = time.monotonic() + args.timeout
        while main.alive() and time.monotonic() < deadline:
            if any(p is not main and p.name != 'recorder' for p in group.dead()):
                break
            time.sleep(0.1)
    finally:
        codes = group.stop()
    result = {
        'config': name,
        'composed': composed,
        'command_latency_ticks': latency,
        'recorder': args.record,
        'exit_codes': codes,
    }
    if stats.is_file():
        result.update(json.loads(stats.read_text()))
    else:
        result['error'] = f'no bridge statistics (logs in {run_dir})'
    m = _CALLBACK.findall(logs['controller'].log_path.read_text(errors='replace'))
    if m:
        result['controller_callback_median_us'] = float(m[-1][0])
        result['controller_callback_p99_us'] = float(m[-1][1])
    return result


def realtime_table(results: list[dict]) -> str:
    """The deadline books of the realtime runs."""
    head = (
        f'{"configuration":<20} {"on time":>9} {"missed":>8} {"of ticks":>9} '
        f'{"worst late":>11} {"mean late":>10}  (lateness of missed ticks, ms)'
    )
    rows = [head, '-' * len(head)]
    for r in results:
        if 'error' in r:
            rows.append(f'{r["config"]:<20} {r["error"]}')
            continue
        frac = r.get('on_time_fraction')
        rows.append(
            f'{r["config"]:<20} '
            f'{(100.0 * frac if frac is not None else float("nan")):>8.2f}% '
            f'{r.get("missed_ticks", -1):>8} {r.get("deadline_ticks", -1):>9} '
            f'{r.get("worst_lateness_ms", float("nan")):>11.2f} '
            f'{r.get("mean_lateness_missed_ms", float("nan")):>10.2f}'
        )
    return '\n'.join(rows)


def table(results: list[dict]) -> str:
    head = (
        f'{"configuration":<20} {"RTF":>6} {"tick median":>12} {"tick p99":>10} '
        f'{"ctl median":>11} {"ctl p99":>9}  (wall per tick and controller callback, us)'
    )
    rows = [head, '-' * len(head)]
    for r in results:
        if 'error' in r:
            rows.append(f'{r["config"]:<20} {r["error"]}')
            continue
        rows.append(
            f'{r["config"]:<20} {r.get("stepping_rtf", float("nan")):>6.3f} '
            f'{r.get("tick_wall_median_us", float("nan")):>12.0f} '
            f'{r.get("tick_wall_p99_us", float("nan")):>10.0f} '
            f'{r.get("controller_callback_median_us", float("nan")):>11.0f} '
            f'{r.get("controller_callback_p99_us", float("nan")):>9.0f}'
        )
    return '\n'.join(rows)


def main(argv=None) -> int:
    args = parse_args(argv)
    if 'DOWNSTEP_ROOT' not in os.environ:
        print('bench_loop: run `source scripts/env.sh` first', file=sys.stderr)
        return 2
    if not args.no_tsc_split:
        scenario = ['--scenario', 'walk', '--speed', str(args.walk)] if args.walk else []
        subprocess.run(
            [
                sys.executable,
                REPO_ROOT / 'scripts' / 'bench_tsc.py',
                *scenario,
                '--duration',
                str(min(args.duration, 3.0)),
            ],
            check=False,
        )
        print(flush=True)
    load0 = os.getloadavg()
    results = []
    with tempfile.TemporaryDirectory(prefix='bench_loop-') as tmp:
        work = Path(tmp)
        n = 0
        for rep in range(args.repeats):
            for name in args.configs:
                composed, latency = CONFIGS[name]
                domain = 1 + (os.getpid() + 7 * n) % 100
                domain = domain + 1 if domain == 42 else domain
                n += 1
                r = run_one(name, composed, latency, args, work, domain)
                r['repeat'] = rep
                results.append(r)
                print(
                    f'[bench_loop] {name} (repeat {rep}): RTF '
                    f'{r.get("stepping_rtf", float("nan")):.3f}'
                    + (
                        f', {100.0 * r["on_time_fraction"]:.2f} % of ticks on time'
                        if r.get('on_time_fraction') is not None
                        else ''
                    ),
                    flush=True,
                )
    load1 = os.getloadavg()
    what = f'walking at {args.walk} m/s' if args.walk is not None else 'standing'
    print(
        f'\nThe graph, real TaskSpaceController {what}, {args.duration} s of sim time per '
        f'run, {args.repeats} repeat(s), recorder {"on" if args.record else "off"}, lockstep '
        f'{"without" if args.no_wait_for_planner else "with"} the planner; load average '
        f'{load0[0]:.2f} -> {load1[0]:.2f} on {os.cpu_count()} cores'
    )
    print(table(results))
    realtime = [r for r in results if CONFIGS[r['config']][1] is None]
    if realtime:
        print(
            f'\nRealtime deadlines (a tick is on time when the command answering its state is '
            f"applied before the next tick's deadline; target {100 * ON_TIME_TARGET:.1f} %):"
        )
        print(realtime_table(realtime))
    if args.json:
        args.json.write_text(
            json.dumps(dict(load_before=load0, load_after=load1, results=results), indent=2)
        )
    return 0 if all('error' not in r for r in results) else 1


if __name__ == '__main__':
    sys.exit(main())
