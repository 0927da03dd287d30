"""The loop bench: real-time factor of the lockstep graph, separate processes against composed;
realtime mode's deadline books (on-time fraction, missed ticks, worst lateness); and the target
table of the real-time work (`--issue-table`): every figure for the Python and the compiled TSC
backend side by side, in one run."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import re
import statistics
import sys
import tempfile
import time

from downstep_controller.params import TSC_BACKENDS

from downstep_tools import graph, tsc_bench
from downstep_tools.launch import ProcessGroup

CONFIGS = {  # name: (composed, command_latency_ticks; None = realtime mode)
    'separate-strict': (False, 0),
    'separate-pipelined': (False, 1),
    'composed-strict': (True, 0),
    'composed-pipelined': (True, 1),
    'separate-realtime': (False, None),
    'composed-realtime': (True, None),
}
LOCKSTEP_CONFIGS = [name for name, (_, latency) in CONFIGS.items() if latency is not None]
TSC = 'one-process'  # the plan's run of tsc_bench.measure (no ROS), beside the CONFIGS names
ON_TIME_TARGET = 0.999  # the realtime benchmark's target on-time fraction [-]
ISSUE_SPEED = 0.6  # every run of the issue table walks flat at this speed [m/s]
ISSUE_DURATION = 20.0  # sim seconds of the issue table's TSC and lockstep runs [s]
ISSUE_REALTIME_DURATION = 60.0  # sim seconds of its realtime run [s]
ISSUE_CONFIGS = (TSC, 'separate-pipelined', 'composed-pipelined', 'separate-realtime')
DESCRIPTION = f"""\
Closed-loop real-time factor of the lockstep graph: separate processes vs composed, strict vs
pipelined lockstep (command_latency_ticks 0 / 1), side by side in one run; or (--issue-table)
the target table of the real-time work, the Python TSC backend beside the compiled one.

Each configuration runs the real bridge, planner and controller (the real TaskSpaceController,
standing by default) with the parameters run_downstep.sh gives them (downstep_tools.graph
RUN_PARAMS) for --duration s of sim time; the bridge stops itself there (max_sim_time_s) and
writes its statistics (stats_path): stepped ticks over the wall time from the first command
(the RTF), and the wall time per tick (median, p99). The controller's own callback time
(median, p99) comes from its log. Configurations (and --tsc-backends, the controller's
tsc_backend; default: controller.yaml's) are interleaved over --repeats, so that they share
the machine's load; the load average is printed. Before the graph runs, the TSC's per-tick time
split (dynamics, assembly, OSQP; scripts/bench_tsc.py, one process, at most 3 s) is measured in
the same run (--no-tsc-split to skip it). Progress goes to stderr, the tables to stdout.
Needs `source scripts/env.sh`.

The realtime configurations (not run by default) step on the wall clock at 2 kHz and report
the bridge's deadline books: the fraction of ticks on time (the command answering state k
applied by the step of tick k, before tick k + 1's deadline), the missed ticks and the worst
lateness; they run --realtime-duration s (default: --duration).

--issue-table: every run walks flat at {ISSUE_SPEED} m/s, for each of --tsc-backends (default:
python compiled), the two backends' runs back to back (and in reverse order on odd repeats):
  1. TSC tick (scripts/bench_tsc.py --scenario walk --speed {ISSUE_SPEED}: the planner walks
     from 2 s), median and p99 [us];
  2. the same run's closed-loop RTF: one process, no middleware;
  3. the graph, separate processes, pipelined (command_latency_ticks 1), recorder on: RTF;
  4. the graph composed (one process), pipelined, recorder on: RTF;
  5. realtime mode, separate processes, recorder on: ticks on time, missed ticks, worst
     lateness (the bridge's deadline books).
Rows 1-4 run --duration s of sim time (default {ISSUE_DURATION:g}), row 5 --realtime-duration
(default {ISSUE_REALTIME_DURATION:g}); the graph walks from 1.5 s, released at
--release-after. The detail tables come first, then the table figure | <backend>... | target
| met?, medians over the repeats. Defaults take about 10-15 minutes on 2 cores; a quick check:

  scripts/bench_loop.py --issue-table --duration 4 --realtime-duration 6

The exit code is 0 when every run gave its figures, whether or not they meet the targets.
Examples:
  scripts/bench_loop.py                                        # the four lockstep configs
  scripts/bench_loop.py --configs separate-realtime --walk 0.5 --duration 60 --record \\
      --no-tsc-split                                           # the realtime benchmark
  scripts/bench_loop.py --issue-table --tsc-backends compiled --json issue.json
"""
_CALLBACK = re.compile(r'callback median (\d+) us, p99 (\d+) us')
NAN = float('nan')


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog='scripts/bench_loop.py',
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        '--issue-table',
        action='store_true',
        help='run the target table of the real-time work (see above)',
    )
    p.add_argument(
        '--duration',
        type=float,
        default=None,
        help=f'sim seconds per run (default 3; --issue-table {ISSUE_DURATION:g}) [s]',
    )
    p.add_argument(
        '--realtime-duration',
        type=float,
        default=None,
        help='sim seconds per realtime run (default: --duration; --issue-table '
        f'{ISSUE_REALTIME_DURATION:g}) [s]',
    )
    p.add_argument('--repeats', type=int, default=1, help='runs of every configuration')
    p.add_argument(
        '--configs',
        nargs='+',
        choices=sorted(CONFIGS),
        default=None,
        help='configurations to run (default: the four lockstep ones; not with --issue-table)',
    )
    p.add_argument(
        '--tsc-backends',
        nargs='+',
        choices=TSC_BACKENDS,
        default=None,
        help="the controller's tsc_backend, each configuration run with each (default: "
        "controller.yaml's; --issue-table: python compiled)",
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
        help='run the recorder (all topics, as run_downstep.sh does) beside the graph '
        '(always on with --issue-table)',
    )
    p.add_argument(
        '--walk',
        type=float,
        default=None,
        metavar='SPEED',
        help='walk at SPEED m/s from t = 1.5 s instead of standing '
        f'(--issue-table: {ISSUE_SPEED})',
    )
    p.add_argument('--release-after', type=float, default=0.5, help='pelvis hold [s]')
    p.add_argument('--timeout', type=float, default=600.0, help='wall limit per run [s]')
    p.add_argument('--json', type=Path, default=None, help='also write every result here')
    p.add_argument(
        '--no-tsc-split', action='store_true', help='skip the TSC time split before the runs'
    )
    args = p.parse_args(argv)
    if args.issue_table:
        given = [
            name
            for name, value in (
                ('--configs', args.configs),
                ('--walk', args.walk),
                ('--record', args.record or None),
                ('--no-tsc-split', args.no_tsc_split or None),
            )
            if value is not None
        ]
        if given:
            p.error(f'--issue-table runs its own configurations; drop {" ".join(given)}')
        args.configs = list(ISSUE_CONFIGS[1:])
        args.walk = ISSUE_SPEED
        args.record = True
        args.duration = ISSUE_DURATION if args.duration is None else args.duration
        if args.realtime_duration is None:
            args.realtime_duration = ISSUE_REALTIME_DURATION
        args.tsc_backends = args.tsc_backends or ['python', 'compiled']
    else:
        args.configs = args.configs or list(LOCKSTEP_CONFIGS)
        args.duration = 3.0 if args.duration is None else args.duration
        if args.realtime_duration is None:
            args.realtime_duration = args.duration
    if not (args.duration > 0 and args.realtime_duration > 0) or args.repeats < 1:
        p.error('--duration and --realtime-duration must be > 0 and --repeats >= 1')
    if args.tsc_backends and len(set(args.tsc_backends)) != len(args.tsc_backends):
        p.error(f'--tsc-backends lists a backend twice: {" ".join(args.tsc_backends)}')
    return args


def plan(args) -> list[tuple[int, str, str | None]]:
    """The runs in order, (repeat, configuration, tsc backend; None = controller.yaml's).
    --issue-table: each figure's runs of the backends back to back, the backends' order
    reversed on odd repeats; otherwise the configurations in turn, each with every backend."""
    backends = list(args.tsc_backends or [None])
    runs = []
    for rep in range(args.repeats):
        if args.issue_table:
            order = backends if rep % 2 == 0 else backends[::-1]
            runs += [(rep, config, b) for config in ISSUE_CONFIGS for b in order]
        else:
            runs += [(rep, config, b) for config in args.configs for b in backends]
    return runs


def run_duration(args, config: str) -> float:
    """Sim seconds of one run of `config`."""
    realtime = config in CONFIGS and CONFIGS[config][1] is None
    return args.realtime_duration if realtime else args.duration


def node_params(args, stats: Path, latency: int | None, backend: str | None = None) -> dict:
    """The nodes' parameters of one run: the run parameters every run gives them
    (graph.RUN_PARAMS, as run_downstep.sh), then the bench's; `latency` None = realtime mode,
    `backend` the controller's tsc_backend (None: its file's)."""
    walk = args.walk is not None
    realtime = latency is None
    return {
        'bridge_node': {
            **graph.RUN_PARAMS['bridge_node'],
            **({'wait_for_planner': False} if args.no_wait_for_planner else {}),
            'mode': 'realtime' if realtime else 'lockstep',
            'command_latency_ticks': latency or 0,
            'release_after_s': args.release_after,
            'max_sim_time_s': args.realtime_duration if realtime else args.duration,
            'stats_path': str(stats),
        },
        'planner_node': {
            **graph.RUN_PARAMS['planner_node'],
            'vx_mps': args.walk if walk else 0.0,
            't_walk_start_s': 1.5 if walk else 1e9,
        },
        'controller_node': {
            **graph.RUN_PARAMS['controller_node'],
            **({'tsc_backend': backend} if backend is not None else {}),
        },
    }


def file_backend() -> str:
    """The tsc_backend of the installed controller.yaml (what a run without override uses)."""
    params = graph.composed_params([])['controller_node']['ros__parameters']
    return str(params.get('tsc_backend', 'compiled'))


def run_one(name: str, args, work: Path, domain: int, backend: str | None = None) -> dict:
    """One graph run of configuration `name`: its bridge statistics and controller callback
    times, or 'error'."""
    composed, latency = CONFIGS[name]
    run_dir = work / f'{name}-{backend or "file"}-{domain}'
    stats = run_dir / 'bridge_stats.json'
    env = dict(
        os.environ,
        ROS_DOMAIN_ID=str(domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        ROS_LOG_DIR=str(run_dir / 'ros'),
        PYTHONUNBUFFERED='1',
    )
    group = ProcessGroup(log_dir=run_dir, env=env)
    params = node_params(args, stats, latency, backend)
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
        'tsc_backend': backend or file_backend(),
        'composed': composed,
        'command_latency_ticks': latency,
        'recorder': args.record,
        'walk_mps': args.walk,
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


def run_tsc(args, backend: str | None, duration: float) -> dict:
    """The one-process run (tsc_bench.measure): walking at --walk, else standing."""
    walk = args.walk is not None
    try:
        out = tsc_bench.measure(
            scenario='walk' if walk else 'stand',
            speed=args.walk if walk else 0.4,
            duration_s=duration,
            tsc_backend=backend,
        )
    except Exception as e:  # noqa: BLE001 - reported in the tables, the other runs go on
        return {'config': TSC, 'tsc_backend': backend, 'error': f'{type(e).__name__}: {e}'}
    return {'config': TSC, **out}


def _get(r: dict, key: str) -> float:
    value = r.get(key)
    return NAN if value is None else value


def _runs_table(head: str, results: list[dict], row) -> str:
    """`head`, a rule, and a line per run: its configuration and backend, then `row(run)` (or
    the run's error)."""
    rows = [head, '-' * len(head)]
    for r in results:
        name = f'{r["config"]:<20} {r.get("tsc_backend", ""):<9}'
        rows.append(f'{name} {r["error"] if "error" in r else row(r)}')
    return '\n'.join(rows)


def realtime_table(results: list[dict]) -> str:
    """The deadline books of the realtime runs."""
    head = (
        f'{"configuration":<20} {"backend":<9} {"on time":>9} {"missed":>8} {"of ticks":>9} '
        f'{"worst late":>11} {"mean late":>10}  (lateness of missed ticks, ms)'
    )

    def row(r: dict) -> str:
        frac = r.get('on_time_fraction')
        return (
            f'{(100.0 * frac if frac is not None else NAN):>8.2f}% '
            f'{r.get("missed_ticks", -1):>8} {r.get("deadline_ticks", -1):>9} '
            f'{_get(r, "worst_lateness_ms"):>11.2f} '
            f'{_get(r, "mean_lateness_missed_ms"):>10.2f}'
        )

    return _runs_table(head, results, row)


def table(results: list[dict]) -> str:
    """RTF, wall per tick and controller callback of the graph runs."""
    head = (
        f'{"configuration":<20} {"backend":<9} {"RTF":>6} {"tick median":>12} {"tick p99":>10} '
        f'{"ctl median":>11} {"ctl p99":>9}  (wall per tick and controller callback, us)'
    )

    def row(r: dict) -> str:
        return (
            f'{_get(r, "stepping_rtf"):>6.3f} '
            f'{_get(r, "tick_wall_median_us"):>12.0f} '
            f'{_get(r, "tick_wall_p99_us"):>10.0f} '
            f'{_get(r, "controller_callback_median_us"):>11.0f} '
            f'{_get(r, "controller_callback_p99_us"):>9.0f}'
        )

    return _runs_table(head, results, row)


@dataclass(frozen=True)
class Figure:
    """One row of the issue table: a figure of the runs of one configuration, its target."""

    label: str
    config: str  # TSC or a CONFIGS name: the runs it is read from
    value: Callable[[dict], float | None]  # the figure of one run (None: not there)
    fmt: str  # format of the value
    op: str | None = None  # '<=' or '>=' the target; None: no target (a detail of the row above)
    target: float | None = None


def _on_time_percent(r: dict) -> float | None:
    frac = r.get('on_time_fraction')
    return None if frac is None else 100.0 * frac


FIGURES = (
    Figure(
        f'1 TSC tick median, walking {ISSUE_SPEED} m/s [us]',
        TSC,
        lambda r: r['controller_tick']['median_us'],
        '.0f',
        '<=',
        150.0,
    ),
    Figure(
        '1 TSC tick p99 [us]', TSC, lambda r: r['controller_tick']['p99_us'], '.0f', '<=', 250.0
    ),
    Figure(
        '2 one process, no middleware: RTF',
        TSC,
        lambda r: r['real_time_factor'],
        '.2f',
        '>=',
        2.5,
    ),
    Figure(
        '3 graph separate, pipelined, rec: RTF',
        'separate-pipelined',
        lambda r: r.get('stepping_rtf'),
        '.2f',
        '>=',
        1.5,
    ),
    Figure(
        '4 graph composed, pipelined, rec: RTF',
        'composed-pipelined',
        lambda r: r.get('stepping_rtf'),
        '.2f',
        '>=',
        2.0,
    ),
    Figure(
        '5 realtime, separate, rec: on time [%]',
        'separate-realtime',
        _on_time_percent,
        '.2f',
        '>=',
        100.0 * ON_TIME_TARGET,
    ),
    Figure('5   missed ticks', 'separate-realtime', lambda r: r.get('missed_ticks'), '.0f'),
    Figure(
        '5   worst lateness [ms]',
        'separate-realtime',
        lambda r: r.get('worst_lateness_ms'),
        '.1f',
    ),
)


def met(op: str | None, value: float | None, target: float | None) -> bool | None:
    """Whether `value` meets `op target`; None when the figure has no target, False when
    there is no value."""
    if op is None:
        return None
    if value is None or not math.isfinite(value):
        return False
    if op == '<=':
        return value <= target
    if op == '>=':
        return value >= target
    raise ValueError(f'unknown target operator {op!r}')


def figure_value(fig: Figure, runs: list[dict], backend: str) -> tuple[float | None, str]:
    """The figure over the runs of its configuration with `backend`: the median over the
    repeats, and a note ('' or why a run gave nothing / fell)."""
    mine = [r for r in runs if r['config'] == fig.config and r.get('tsc_backend') == backend]
    values, notes = [], []
    for r in mine:
        if 'error' in r:
            notes.append('error')
            continue
        if r.get('fell_at_s') is not None:
            notes.append('fell')
        v = fig.value(r)
        if v is not None and math.isfinite(v):
            values.append(float(v))
    if not mine:
        notes.append('not run')
    value = statistics.median(values) if values else None
    return value, ', '.join(sorted(set(notes)))


def issue_rows(runs: list[dict], backends: list[str]) -> list[dict]:
    """The issue table's rows: per figure its value, note and met? per backend."""
    rows = []
    for fig in FIGURES:
        row = {'figure': fig.label, 'target': None, 'values': {}, 'notes': {}, 'met': {}}
        if fig.op is not None:
            row['target'] = f'{fig.op} {fig.target:g}'
        for b in backends:
            value, note = figure_value(fig, runs, b)
            row['values'][b] = value
            row['notes'][b] = note
            row['met'][b] = met(fig.op, value, fig.target)
        rows.append(row)
    return rows


def _cell(fig: Figure, value: float | None, note: str) -> str:
    text = '-' if value is None else format(value, fig.fmt)
    return f'{text} ({note})' if note else text


def issue_table(runs: list[dict], backends: list[str]) -> str:
    """figure | <backend>... | target | met? (one yes/no per backend, in column order)."""
    rows = issue_rows(runs, backends)
    yes_no = {True: 'yes', False: 'no', None: ''}
    cells = []
    for fig, row in zip(FIGURES, rows, strict=True):
        met_cells = [yes_no[row['met'][b]] for b in backends]
        cells.append(
            [
                fig.label,
                *(_cell(fig, row['values'][b], row['notes'][b]) for b in backends),
                row['target'] or '',
                '/'.join(met_cells) if fig.op is not None else '',
            ]
        )
    head = ['figure', *backends, 'target', f'met? ({"/".join(backends)})']
    widths = [max(len(str(c[i])) for c in [head, *cells]) for i in range(len(head))]

    def line(c):
        padded = [str(x).rjust(w) for x, w in zip(c, widths, strict=True)]
        padded[0] = str(c[0]).ljust(widths[0])
        return ' | '.join(padded).rstrip()

    out = [line(head), '-+-'.join('-' * w for w in widths)]
    return '\n'.join([*out, *(line(c) for c in cells)])


def _progress(text: str) -> None:
    print(f'[bench_loop] {text}', file=sys.stderr, flush=True)


def _summary(config: str, r: dict) -> str:
    if 'error' in r:
        return r['error']
    if config == TSC:
        fell = f', FELL at {r["fell_at_s"]:.2f} s' if r.get('fell_at_s') is not None else ''
        return (
            f'tick median {r["controller_tick"]["median_us"]:.0f} us, p99 '
            f'{r["controller_tick"]["p99_us"]:.0f} us, RTF {r["real_time_factor"]:.3f}{fell}'
        )
    text = f'RTF {_get(r, "stepping_rtf"):.3f}'
    if r.get('on_time_fraction') is not None:
        text += f', {100.0 * r["on_time_fraction"]:.2f} % of ticks on time'
    return text


def _load() -> str:
    return ', '.join(f'{x:.2f}' for x in os.getloadavg())


def main(argv=None) -> int:
    args = parse_args(argv)
    if 'DOWNSTEP_ROOT' not in os.environ:
        print('bench_loop: run `source scripts/env.sh` first', file=sys.stderr)
        return 2
    load0 = os.getloadavg()
    _progress(f'load average {_load()} (1, 5, 15 min) on {os.cpu_count()} cores')
    tsc_runs, results = [], []
    if not args.issue_table and not args.no_tsc_split:  # the time split before the graph
        for b in args.tsc_backends or [None]:
            t0 = time.monotonic()
            _progress(f'TSC time split, {b or "the built-in"} backend ...')
            r = run_tsc(args, b, min(args.duration, 3.0))
            tsc_runs.append({**r, 'repeat': 0})
            _progress(f'  {time.monotonic() - t0:.1f} s wall: {_summary(TSC, r)}')
    runs = plan(args)
    with tempfile.TemporaryDirectory(prefix='bench_loop-') as tmp:
        work = Path(tmp)
        for n, (rep, config, b) in enumerate(runs):
            duration = run_duration(args, config)
            what = f'{config}, {b or "controller.yaml"} backend, {duration:g} s sim'
            _progress(f'run {n + 1}/{len(runs)} (repeat {rep}): {what} ...')
            t0 = time.monotonic()
            if config == TSC:
                r = run_tsc(args, b, duration)
            else:
                domain = 1 + (os.getpid() + 7 * n) % 100
                domain = domain + 1 if domain == 42 else domain
                r = run_one(config, args, work, domain, b)
            r['repeat'] = rep
            wall = time.monotonic() - t0
            r['bench_wall_s'] = wall
            (tsc_runs if config == TSC else results).append(r)
            _progress(f'  {wall:.1f} s wall: {_summary(config, r)}; load average {_load()}')
    load1 = os.getloadavg()
    loads = f'load average {load0[0]:.2f} -> {load1[0]:.2f} on {os.cpu_count()} cores'
    for r in tsc_runs:
        text = r['error'] if 'error' in r else tsc_bench.report(r)
        print(f'{text}\n')
    what = f'walking at {args.walk} m/s' if args.walk is not None else 'standing'
    durations = f'{args.duration:g} s of sim time per run'
    if any(CONFIGS[r['config']][1] is None for r in results):
        durations += f' (realtime {args.realtime_duration:g} s)'
    print(
        f'The graph, real TaskSpaceController {what}, {durations}, {args.repeats} repeat(s), '
        f'recorder {"on" if args.record else "off"}, lockstep '
        f'{"without" if args.no_wait_for_planner else "with"} the planner; {loads}'
    )
    print(table(results))
    realtime = [r for r in results if CONFIGS[r['config']][1] is None]
    if realtime:
        print(
            f'\nRealtime deadlines (a tick is on time when the command answering its state is '
            f"applied before the next tick's deadline; target {100 * ON_TIME_TARGET:.1f} %):"
        )
        print(realtime_table(realtime))
    rows = None
    if args.issue_table:
        rows = issue_rows(tsc_runs + results, args.tsc_backends)
        print(
            f'\nThe real-time targets, walking flat at {ISSUE_SPEED} m/s: TSC and RTFs over '
            f'{args.duration:g} s of sim time, realtime {args.realtime_duration:g} s; medians '
            f'over {args.repeats} repeat(s); {loads}'
        )
        print(issue_table(tsc_runs + results, args.tsc_backends))
    if args.json:
        doc = {
            'mode': 'issue-table' if args.issue_table else 'configs',
            'args': {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
            'load_before': load0,
            'load_after': load1,
            'tsc': tsc_runs,
            'results': results,
        }
        if rows is not None:
            doc['issue_table'] = rows
        args.json.write_text(json.dumps(doc, indent=2))
    return 0 if all('error' not in r for r in tsc_runs + results) else 1


if __name__ == '__main__':
    sys.exit(main())
