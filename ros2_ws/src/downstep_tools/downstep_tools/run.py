"""The main job: start bridge, planner, controller and recorder, run a scenario, summarise the bag.

The command line of scripts/run_downstep.sh (`parse_args`, `main`); its exit codes are
`EXIT_CODES` (`exit_code` decides, the first fault first). Every argument the graph would reject
is refused (exit 2) before anything starts: the downstep by the bridge's own terrain rules
(`terrain_check`), a bag that is not `.mcap` or whose folder cannot be written, an event after
the run's end, a ROS domain another run holds.

Each run holds its ROS_DOMAIN_ID for its life (`domains.lease_run_domain`): --domain-id or a set
ROS_DOMAIN_ID if no other run holds it, else a free one. The domain is printed at the start and
written, with the pid, into `<bag stem>-run.json` beside the bag (`run_file`; what
`inject_downstep.py --run` reads) and into the summary (`domain_id`).
"""

from __future__ import annotations

import argparse
from datetime import datetime
import json
import math
import os
from pathlib import Path
import signal
import sys
import time

from downstep_tools import domains, gait, graph, terrain_check, viewer
from downstep_tools import summary as run_summary
from downstep_tools.bags.recover import BagError, bag_problem, recover_bag
from downstep_tools.launch import REPO_ROOT, ProcessGroup
from downstep_tools.params_cli import name_value_overrides

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_FELL, EXIT_STALLED, EXIT_NOT_REALISED = 0, 1, 2, 3, 4, 5
EXIT_INTERRUPTED = 130
EXIT_CODES = {
    EXIT_OK: 'the robot walked (or stood, with --stand) to the end',
    EXIT_ERROR: 'another error (a missing file, a failed start)',
    EXIT_USAGE: 'bad arguments',
    EXIT_FELL: 'the robot fell',
    EXIT_STALLED: 'a node died, or the graph did not come up or stalled (the node is named)',
    EXIT_NOT_REALISED: (
        'the scenario was not realised: the bridge rejected the event, no foot met the section, '
        'or the foot that met it never stood on its floor (the reason is printed)'
    ),
    EXIT_INTERRUPTED: 'interrupted (Ctrl-C or SIGTERM); the bag and the summary are complete',
}
MAX_DEPTH_M = 0.3
RECORDER_START_TIMEOUT_S = 30.0  # longest wait for the recorder's subscriptions [s wall]


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog='scripts/run_downstep.sh',
        description='Run Cassie through a downstep scenario in the ROS 2 graph and record it to '
        "MCAP. With no arguments: the paper's headline case, an unplanned 10 cm downstep at "
        '0.6 m/s.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        epilog='exit codes: '
        + '; '.join(f'{code} {text}' for code, text in sorted(EXIT_CODES.items())),
    )
    p.add_argument('--scenario', choices=('flat', 'planned', 'unplanned'), default='unplanned')
    p.add_argument(
        '--height', type=float, default=0.10, help='downstep depth, positive = down [m]'
    )
    p.add_argument('--speed', type=float, default=0.6, help='commanded forward speed [m/s]')
    p.add_argument(
        '--duration',
        type=float,
        default=10.0,
        help='sim seconds of walking after walking starts [s]',
    )
    p.add_argument(
        '--at',
        type=float,
        default=None,
        help='sim time of the downstep event [s] (default: 3 s after walking starts)',
    )
    p.add_argument(
        '--length',
        type=float,
        default=float('nan'),
        help='lowered section length [m]; default one step, "inf" for a curb',
    )
    p.add_argument(
        '--bag',
        type=Path,
        default=None,
        help='MCAP file to write, ending in .mcap (default runs/<stamp>-<scenario>/); the '
        'summary <stem>.json, the run file <stem>-run.json and the logs go beside it',
    )
    p.add_argument(
        '--realtime',
        action='store_true',
        help='bridge steps on the wall clock (free-running); the summary reports the on-time '
        'fraction, the missed deadlines and the worst lateness',
    )
    p.add_argument(
        '--no-force-embedding',
        action='store_true',
        help='turn off the GRF band constraint in the TSC (for comparison)',
    )
    p.add_argument('--release-after', type=float, default=1.0, help='pelvis hold time [s]')
    p.add_argument(
        '--walk-start',
        type=float,
        default=2.0,
        help='sim time walking starts [s]',
    )
    p.add_argument('--stand', action='store_true', help='stand only, no walking')
    p.add_argument(
        '--no-plots',
        action='store_true',
        help='do not write the figures (scripts/plot_bag.py: <bag stem>_downstep.png and '
        '_overview.png beside the bag)',
    )
    p.add_argument(
        '--composed',
        action='store_true',
        help='bridge, planner and controller in one process with one executor '
        '(scripts/run_composed.py); the recorder stays a separate process',
    )
    p.add_argument(
        '--pipelined',
        action='store_true',
        help='lockstep with command_latency_ticks 1: tick k is stepped with the command of '
        'state k-1, so simulator and controller compute in parallel (deterministic)',
    )
    p.add_argument(
        '--expected-step-length',
        type=float,
        default=None,
        help='the step length the bridge assumes when it places the section automatically '
        '(terrain.expected_step_length_m) [m] (default: (t_ssp + t_dsp) x |speed| = 0.45 s x '
        '|speed|, within [0.2, 0.45] m)',
    )
    p.add_argument(
        '--record-exclude',
        default=None,
        metavar='REGEX',
        help='topics the recorder leaves out (record_bag.py --exclude), e.g. the 2 kHz ones for '
        'a small bag: "^/(clock|cassie/state|cassie/torque_command.*|cassie/joint_states)$" '
        '(the summary and scripts/plot_bag.py need only /cassie/state/low_rate, /cassie/odom, '
        'the foot wrenches, /controller/status, /planner/reference and /downstep/*)',
    )
    p.add_argument(
        '--planner-param',
        action='append',
        default=[],
        metavar='NAME=VALUE',
        help='override one planner_node parameter (planner.yaml), e.g. descent_speed_mps=1.2; '
        'repeatable',
    )
    p.add_argument(
        '--domain-id',
        type=int,
        default=None,
        help=f'ROS_DOMAIN_ID of the run, 0..{domains.MAX_DOMAIN_ID}; refused if another run '
        'holds it; None: $ROS_DOMAIN_ID if set, else a free domain leased for the run',
    )
    p.add_argument(
        '--stall-timeout',
        type=float,
        default=30.0,
        help='wall seconds without sim progress before the run is declared stalled [s]',
    )
    p.add_argument(
        '--viewer',
        action='store_true',
        help="open MuJoCo's passive viewer on the bridge's model, following the run (a process "
        'of its own, downstep_tools.viewer; closing it does not end the run); needs a display, '
        'refused (exit 2) without one',
    )
    args = p.parse_args(argv)
    errors = []
    if args.viewer and viewer.display_problem():
        errors.append(f'--viewer: {viewer.display_problem()}')
    if not (0.0 <= args.height <= MAX_DEPTH_M) or math.isnan(args.height):
        errors.append(f'--height must be in [0, {MAX_DEPTH_M}] m, got {args.height}')
    if not (-1.5 <= args.speed <= 1.5):
        errors.append(f'--speed must be in [-1.5, 1.5] m/s, got {args.speed}')
    if not (args.duration > 0):
        errors.append(f'--duration must be > 0 s, got {args.duration}')
    if args.expected_step_length is not None and not (0.1 <= args.expected_step_length <= 1.0):
        errors.append(
            f'--expected-step-length must be in [0.1, 1.0] m, got {args.expected_step_length}'
        )
    if not (math.isnan(args.length) or args.length > 0):
        errors.append(f'--length must be > 0 m or inf, got {args.length}')
    elif args.scenario != 'flat' and not errors:
        why = terrain_check.bridge_refusal(args.scenario, args.height, args.length)
        if why:
            errors.append(f'the bridge would reject this downstep (--height, --length): {why}')
    if args.scenario == 'flat' and args.at is not None:
        errors.append('--at has no meaning with --scenario flat')
    if args.bag is not None and args.bag.suffix != '.mcap':
        errors.append(
            f'--bag must end in .mcap, got {args.bag} (the summary <stem>.json and the run '
            'file <stem>-run.json go beside it)'
        )
    errors += domain_errors(args)
    args.planner_overrides, bad = name_value_overrides(args.planner_param)
    errors += [f'--planner-param {e}' for e in bad]
    if errors:
        p.error('; '.join(errors))
    if args.stand:
        args.walk_start = math.inf
    at_given = args.at is not None
    if args.at is None:
        args.at = (args.release_after if args.stand else args.walk_start) + 3.0
    if args.scenario != 'flat' and not (args.at < sim_end_time(args)):
        which = f'--at {args.at:g} s' if at_given else f'the event time {args.at:g} s (default)'
        p.error(
            f'{which} is not before the end of the run at sim time {sim_end_time(args):g} s '
            '(the start of walking, or of standing with --stand, + --duration): no downstep '
            'would happen; lengthen --duration or move --at'
        )
    return args


def domain_errors(args) -> list[str]:
    """Check --domain-id, else ROS_DOMAIN_ID, and set `args.domain_id` and
    `args.domain_source` ('--domain-id', 'ROS_DOMAIN_ID', or 'leased' when neither is set)."""
    top = domains.MAX_DOMAIN_ID
    if args.domain_id is not None:
        args.domain_source = '--domain-id'
        if not 0 <= args.domain_id <= top:
            return [f'--domain-id must be in [0, {top}], got {args.domain_id}']
        return []
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        args.domain_source = 'leased'
        return []
    args.domain_source = 'ROS_DOMAIN_ID'
    if not text.isdigit() or not 0 <= int(text) <= top:
        return [
            f'ROS_DOMAIN_ID={text!r} in the environment is not a domain id in [0, {top}]; '
            'unset it to lease a free one, or pass --domain-id'
        ]
    args.domain_id = int(text)
    return []


def bridge_step_length(args) -> float:
    """The bridge's terrain.expected_step_length_m for this run: --expected-step-length, else
    the planner's gait at --speed (its t_ssp_s and t_dsp_s, with the --planner-param
    overrides of them) [m]."""
    if args.expected_step_length is not None:
        return args.expected_step_length
    from downstep_planner.params import PlannerParams

    timing = {
        k: float(v) for k, v in args.planner_overrides.items() if k in ('t_ssp_s', 't_dsp_s')
    }
    return gait.expected_step_length(args.speed, PlannerParams(**timing))


def default_bag(scenario: str) -> Path:
    stamp = datetime.now().strftime('%Y%m%d-%H%M%S')
    return REPO_ROOT / 'runs' / f'{stamp}-{scenario}' / f'{scenario}.mcap'


def run_file_path(bag: Path) -> Path:
    """The run file beside the bag, written at the start: domain_id, pid, bag, logs."""
    return bag.with_name(f'{bag.stem}-run.json')


def bridge_stats_path(bag: Path) -> Path:
    """The bridge's statistics file of a run (its stats_path): beside the bag."""
    return bag.with_name(f'{bag.stem}-bridge_stats.json')


def sim_end_time(args) -> float:
    start = args.release_after if args.stand else args.walk_start
    return start + args.duration


def figures_line(bag: Path) -> str:
    """The run's figures (scripts/plot_bag.py) beside the bag, as the 'figures:' line says
    them; a failure is reported on stderr and in the line, not raised: the bag and the summary
    are written already."""
    try:
        from downstep_tools import plots  # matplotlib: imported only when plotting

        return ' '.join(str(p) for p in plots.write_figures(bag))
    except Exception as exc:  # noqa: BLE001 - any plotting failure must not lose the run
        print(f'run_downstep: the figures failed: {exc!r}', file=sys.stderr)
        return f'none (plotting failed: {exc}); retry with scripts/plot_bag.py {bag}'


def recover_run_bag(bag: Path) -> dict | None:
    """Recover the bag of a recorder that died (no summary, index or footer) in place: the
    truncated file is kept as `<bag>.truncated`, the recovered bag (bags.recover) takes its
    name, so that the summary and the figures come from it. Returns what was recovered (the
    summary's `bag_recovery`), None when nothing could be (the truncated file stays)."""
    kept = bag.with_name(bag.name + '.truncated')
    bag.replace(kept)
    try:
        recovery = recover_bag(kept, bag)
    except BagError as exc:
        print(f'run_downstep: the recorder left a truncated bag: {exc}', file=sys.stderr)
        return None
    print(
        f'run_downstep: the recorder left a truncated bag (no summary): {recovery.describe()}; '
        f'the truncated file is kept as {kept}',
        file=sys.stderr,
    )
    s = recovery.summary
    return {
        'truncated_bag': str(kept),
        'messages': recovery.messages,
        'chunks': recovery.chunks,
        'bytes_dropped': recovery.bytes_dropped,
        'last_log_time_s': None if s.end_time_ns is None else s.end_time_ns * 1e-9,
    }


def exit_code(outcome: str, fell: bool, scenario_problem: str | None = None) -> int:
    """The run's exit code from the monitor's outcome, the summary's fall and its
    `scenario_problem`: the first fault decides, so a node that died (or a stall) before the
    robot fell is 4, not 3; a fall (3) outranks a scenario not realised (5), which a fall
    before the section leaves unrealised by itself."""
    if outcome == 'interrupted':
        return EXIT_INTERRUPTED
    if outcome in ('died', 'stalled'):
        return EXIT_STALLED
    if outcome == 'error':
        return EXIT_ERROR
    if fell or outcome == 'fell':
        return EXIT_FELL
    return EXIT_NOT_REALISED if scenario_problem else EXIT_OK


def usage_error(text: str) -> int:
    print(f'run_downstep: error: {text}', file=sys.stderr)
    return EXIT_USAGE


def main(argv=None) -> int:
    args = parse_args(argv)
    bag = (args.bag or default_bag(args.scenario)).resolve()
    if bag.exists():
        return usage_error(f'{bag} exists; choose another --bag')
    try:
        bag.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return usage_error(f'cannot create the folder of --bag {bag}: {exc.strerror or exc}')
    if not os.access(bag.parent, os.W_OK | os.X_OK):
        return usage_error(f'the folder of --bag {bag} is not writable')
    removed = domains.clean_stale_shm()
    if removed:
        print(f'run_downstep: removed {len(removed)} stale Fast DDS shared-memory files')
    run_file = run_file_path(bag)
    try:
        lease = domains.lease_run_domain(
            args.domain_id, {'pid': os.getpid(), 'run_file': str(run_file)}
        )
    except domains.DomainHeldError as exc:
        return usage_error(
            f'{exc}; pass another --domain-id, or neither --domain-id nor ROS_DOMAIN_ID to '
            'lease a free domain'
        )
    try:
        record = {
            'domain_id': lease.domain_id,
            'domain_source': args.domain_source,
            'pid': os.getpid(),
            'bag': str(bag),
            'logs': str(bag.parent / f'{bag.stem}-logs'),
            'started': datetime.now().isoformat(timespec='seconds'),
        }
        run_file.write_text(json.dumps(record, indent=2) + '\n')
        print(
            f'run_downstep: ROS_DOMAIN_ID {lease.domain_id} ({args.domain_source}); run file '
            f'{run_file}',
            flush=True,
        )
        return run_graph(args, bag, lease.domain_id)
    finally:
        lease.release()


def run_graph(args, bag: Path, domain_id: int) -> int:
    """Start the graph on `domain_id`, run the scenario, summarise the bag; the exit code."""
    run_dir = bag.parent
    log_dir = run_dir / f'{bag.stem}-logs'

    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_LOG_DIR'] = str(log_dir / 'ros')
    os.environ.update(
        {k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOG_DIR')}
    )

    group = ProcessGroup(log_dir=log_dir, env=env)
    viewers = ProcessGroup(log_dir=log_dir, env=env)
    t_wall0 = time.monotonic()
    interrupted = {'flag': False}

    def on_signal(signum, _frame):
        interrupted['flag'] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    from downstep_tools.monitor import RunMonitor  # rclpy import after the environment is set

    monitor = None
    outcome = 'error'
    dead_nodes: list[str] = []
    try:
        ready_file = log_dir / 'recorder.ready'
        recorder = group.start(
            'recorder',
            [
                sys.executable,
                '-m',
                'downstep_tools.bags.recorder_node',
                '--all',
                '--output',
                bag,
                '--ready-file',
                ready_file,
                *(['--exclude', args.record_exclude] if args.record_exclude else []),
            ],
        )
        # The recorder's subscriptions exist before the graph's publishers: they match as the
        # nodes start (the bridge's start gate then waits until the states arrive).
        deadline = time.monotonic() + RECORDER_START_TIMEOUT_S
        while not ready_file.exists() and recorder.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        bridge_params = {
            **graph.RUN_PARAMS['bridge_node'],
            # the start gate: the bridge steps once the recorder receives its states, so the
            # bag holds the run from tick 0 (the recorder publishes /recorder/ready)
            'wait_for_recorder': True,
            'mode': 'realtime' if args.realtime else 'lockstep',
            'stats_path': str(bridge_stats_path(bag)),
            'release_after_s': args.release_after,
            'command_latency_ticks': 1 if args.pipelined else 0,
            # automatic placement centres the section on the next foothold: tell the bridge
            # the gait's step length (planner.yaml: one step = (t_ssp + t_dsp) x speed); with
            # the bridge's default 0.3 m the 0.6 m/s gait (steps 0.23-0.27 m) landed its foot
            # on the near edge of an unplanned section (heel on the level ground)
            'terrain.expected_step_length_m': bridge_step_length(args),
        }
        planner_params = {
            **graph.RUN_PARAMS['planner_node'],
            'vx_mps': args.speed,
            't_walk_start_s': (1e9 if math.isinf(args.walk_start) else args.walk_start),
            **args.planner_overrides,
        }
        controller_params = {
            **graph.RUN_PARAMS['controller_node'],
            'force_embedding': not args.no_force_embedding,
        }
        params = {
            'bridge_node': bridge_params,
            'planner_node': planner_params,
            'controller_node': controller_params,
        }
        if args.composed:
            group.start('composed', graph.composed_command(params))
        else:
            for name in graph.NODES:  # bridge, planner, controller
                group.start(name.removesuffix('_node'), graph.node_command(name, params[name]))
        event = None
        if args.scenario != 'flat':
            event = {
                'kind': args.scenario,
                'depth': args.height,
                'length': args.length,
                'at': args.at,
            }
        if args.viewer:  # its own group: a closed viewer window is not a dead node
            viewers.start('viewer', [sys.executable, '-m', 'downstep_tools.viewer'])
        monitor = RunMonitor(event, sim_end_time(args), bridge_stats_path(bag))
        outcome = monitor.run(
            stop=lambda: interrupted['flag'],
            dead=group.dead,
            stall_timeout_s=args.stall_timeout,
        )
        if outcome == 'died':
            dead_nodes = [p.name for p in group.dead()]
            print(f'run_downstep: {", ".join(dead_nodes)} exited during the run', file=sys.stderr)
        elif outcome == 'stalled' and monitor.hung:
            h = monitor.hung
            print(
                f'run_downstep: {h["node"]} silent for {h["silent_s"]:.2f} s at tick {h["tick"]} '
                '(the bridge holds the robot: damping, pelvis hold)',
                file=sys.stderr,
            )
    except FileNotFoundError as exc:
        print(f'run_downstep: {exc}', file=sys.stderr)
        outcome = 'error'
    finally:
        if monitor is not None:
            monitor.close()
        codes = group.stop(first=('bridge', 'composed'))
        codes |= viewers.stop()
    wall_s = time.monotonic() - t_wall0

    for proc in group.processes + viewers.processes:
        if codes.get(proc.name, 0) not in (0, -2, 130) and outcome != 'interrupted':
            print(
                f'--- {proc.name} exited with {codes[proc.name]}; last lines of '
                f'{proc.log_path}:\n{proc.log_tail()}',
                file=sys.stderr,
            )
    problem = bag_problem(bag)
    recovery = None
    if problem is not None and ' is truncated' in problem:  # the recorder died: no summary
        recovery = recover_run_bag(bag)
        problem = bag_problem(bag)
    if problem is not None:
        what = 'no bag was written' if not bag.exists() else f'no usable bag: {problem}'
        print(f'run_downstep: {what} ({outcome}); logs in {log_dir}', file=sys.stderr)
        code = exit_code(outcome, fell=False)
        return EXIT_ERROR if code in (EXIT_OK, EXIT_FELL) else code  # no bag: not a result

    summary = run_summary.summarise(
        bag,
        scenario=args.scenario,
        speed=args.speed,
        walk_start_s=args.walk_start,
        wall_s=wall_s,
        stand=args.stand,
        t_end_s=sim_end_time(args),
        bridge_stats=bridge_stats_path(bag),
    )
    summary['domain_id'] = domain_id
    summary['bag_recovery'] = recovery
    summary['outcome'] = outcome
    summary['dead_nodes'] = dead_nodes
    summary['hung_node'] = monitor.hung_node if monitor is not None else None
    code = exit_code(outcome, summary['fell'], summary.get('scenario_problem'))
    summary['exit_code'] = code
    summary['exit_reason'] = EXIT_CODES[code]
    summary_path = bag.with_suffix('.json')
    summary_path.write_text(json.dumps(summary, indent=2, sort_keys=True))
    print(run_summary.one_line(summary))
    print(f'bag: {bag}\nsummary: {summary_path}\nlogs: {log_dir}')
    if not args.no_plots:
        print(f'figures: {figures_line(bag)}')
    if code == EXIT_NOT_REALISED:
        print(f'run_downstep: {summary["scenario_problem"]}', file=sys.stderr)
    if code != EXIT_OK:
        print(f'run_downstep: exit {code}: {EXIT_CODES[code]}', file=sys.stderr)
    return code


if __name__ == '__main__':
    sys.exit(main())
