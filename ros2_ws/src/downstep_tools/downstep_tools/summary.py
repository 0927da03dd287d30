"""Summary of a run from its MCAP bag: fall, distance, speed, touchdowns, TSC, downstep; and from
the bridge's statistics file, how it stepped (realtime: the deadline books).

The robot's figures come only from standard readers' output (mcap + mcap_ros2 decoding with the
schemas in the bag), so it judges the run from the recorded ground truth, never from the
controller's own belief. The stepping figures are the bridge's own (its stats_path JSON,
`cassie_mujoco_bridge.run_stats`): in realtime mode the on-time fraction, the missed ticks and
the worst lateness (`cassie_mujoco_bridge.deadlines`).
"""

from __future__ import annotations

from collections import defaultdict
import json
import math
from pathlib import Path

from downstep_common.command_channel import UNPAIRED_TOPIC
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np

from downstep_tools import series as bag_series
from downstep_tools.bags.recover import check_bag
from downstep_tools.gait import FALL_HEIGHT_M
from downstep_tools.series import stamp_s


def read_topics(bag: Path, topics: set[str]) -> dict:
    """Decoded messages per topic, in log-time order: {topic: [(t_log_s, msg), ...]}; a
    truncated, empty or non-MCAP bag is a BagError (one line, pointing to recover_bag.py)."""
    check_bag(bag)
    out = defaultdict(list)
    with open(bag, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
            topics=list(topics)
        ):
            out[channel.topic].append((message.log_time * 1e-9, decoded))
    return out


def yaw_of(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def summarise(
    bag: Path,
    scenario: str,
    speed: float,
    walk_start_s: float,
    wall_s: float,
    stand: bool = False,
    t_end_s: float = math.inf,
    bridge_stats: Path | None = None,
) -> dict:
    """The run's figures from its bag, over sim time [start, t_end_s]: what the bag holds after
    the run's end (the graph shutting down) is not part of the run; with `bridge_stats` (the
    bridge's statistics JSON) its stepping figures too (`stepping_figures`)."""
    data = read_topics(
        bag,
        {
            '/cassie/odom',
            '/cassie/foot_wrench/left',
            '/cassie/foot_wrench/right',
            '/controller/status',
            '/downstep/decision',
        },
    )
    odom = data.get('/cassie/odom', [])
    summary: dict = {
        'scenario': scenario,
        'speed_command_mps': speed,
        'wall_time_s': wall_s,
        'bag': str(bag),
    }
    if bridge_stats is not None:
        summary.update(stepping_figures(bridge_stats))
    if not odom:
        summary.update(fell=True, error='no /cassie/odom in the bag', sim_time_s=0.0)
        return summary
    odom = [(c, m) for c, m in odom if stamp_s(m) <= t_end_s + 1e-6] or odom[:1]
    t = np.array([stamp_s(m) for _, m in odom])
    p = np.array(
        [[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for _, m in odom]
    )
    yaw = np.array([yaw_of(m.pose.pose.orientation) for _, m in odom])
    sim_s = float(t[-1])
    fell_idx = np.flatnonzero(p[:, 2] < FALL_HEIGHT_M)
    walk_t0 = walk_start_s if not stand and math.isfinite(walk_start_s) else t[0]
    walking = t >= walk_t0
    if walking.sum() < 2:
        walking = np.ones_like(t, dtype=bool)
    tw, pw = t[walking], p[walking]
    distance = float(pw[-1, 0] - pw[0, 0])
    duration = float(tw[-1] - tw[0])
    summary.update(
        sim_time_s=sim_s,
        real_time_factor=sim_s / wall_s if wall_s > 0 else math.nan,
        fell=bool(fell_idx.size),
        fall_time_s=float(t[fell_idx[0]]) if fell_idx.size else None,
        pelvis_height_min_m=float(p[:, 2].min()),
        pelvis_height_end_m=float(p[-1, 2]),
        distance_m=distance,
        lateral_drift_m=float(pw[-1, 1] - pw[0, 1]),
        mean_speed_mps=distance / duration if duration > 0 else 0.0,
        heading_change_rad=float(np.unwrap(yaw[walking])[-1] - np.unwrap(yaw[walking])[0]),
    )
    n_td = 0
    for side in ('left', 'right'):
        w = data.get(f'/cassie/foot_wrench/{side}', [])
        if w:
            tt = np.array([stamp_s(m) for _, m in w])
            fz = np.array([m.wrench.force.z for _, m in w])
            n_td += int(bag_series.touchdowns(tt, fz).size)
    summary['touchdowns'] = n_td
    status = [
        (c, m) for c, m in data.get('/controller/status', []) if stamp_s(m) <= t_end_s + 1e-6
    ]
    if status:
        solve = np.array([m.qp_solve_time for _, m in status])
        tick = np.array([m.tick_time for _, m in status])
        summary.update(
            tsc_solve_time_median_us=float(np.median(solve) * 1e6),
            tsc_solve_time_p99_us=float(np.percentile(solve, 99) * 1e6),
            tsc_tick_time_median_us=float(np.median(tick) * 1e6),
            tsc_tick_time_p99_us=float(np.percentile(tick, 99) * 1e6),
            qp_failures=int(sum(1 for _, m in status if m.qp_status != 1)),
            backup_ticks=int(sum(1 for _, m in status if m.backup_in_use)),
            fallback_ticks=int(sum(1 for _, m in status if m.fallback_in_use)),
            status_messages=len(status),
        )
    summary['events'] = [
        {'t_s': stamp_s(m), 'accepted': bool(m.accepted), 'reason': m.reason}
        for _, m in data.get('/downstep/decision', [])
    ]
    if scenario != 'flat':
        try:
            series = bag_series.load(bag)
            facts = bag_series.downstep_facts(series, speed)
        except Exception as exc:  # a summary must still be written
            facts = {'present': False, 'error': f'{type(exc).__name__}: {exc}'}
        summary['downstep'] = facts
    summary.update(recorder_counts(bag))
    summary['scenario_problem'] = scenario_problem(summary)
    return summary


def scenario_problem(s: dict) -> str | None:
    """Why a downstep run did not realise its scenario (the run script's exit 5), or None: the
    bridge rejected a downstep event (its reason), the bag has no lowered section, no foot met
    the section before the end, or the foot that met it never stood on its floor (it bridged
    the near edge: `series.downstep_facts` 'floor_reached'). A flat run always realises it."""
    if s.get('scenario') == 'flat':
        return None
    rejected = [e for e in s.get('events', []) if not e['accepted']]
    if rejected:
        e = rejected[0]
        return f'the bridge rejected the downstep event at {e["t_s"]:.3f} s: {e["reason"]}'
    d = s.get('downstep') or {}
    if not d.get('present'):
        why = f' ({d["error"]})' if d.get('error') else ''
        return f'the bag holds no lowered section{why}'
    met = d.get('met')
    if not met:
        return 'no foot met the lowered section before the run ended'
    if not met.get('floor_reached', False):
        return (
            'the foot that met the section never stood on its floor (it bridged the near '
            'edge; the robot did not step down)'
        )
    return None


DEADLINE_KEYS = (
    'deadline_ticks',
    'on_time_ticks',
    'missed_ticks',
    'unanswered_ticks',
    'on_time_fraction',
    'worst_lateness_ms',
    'mean_lateness_missed_ms',
)


def stepping_figures(path: Path) -> dict:
    """The bridge's statistics (`bridge`: its JSON as written) and, in realtime mode, its
    deadline books (`deadlines`); `bridge` None when the file is missing (the bridge did not
    exit cleanly), which a realtime summary says rather than leaving the books out."""
    path = Path(path)
    if not path.is_file():
        return {'bridge': None, 'bridge_stats_path': str(path)}
    stats = json.loads(path.read_text())
    out: dict = {'bridge': stats, 'bridge_stats_path': str(path)}
    if stats.get('mode') == 'realtime':
        out['deadlines'] = {k: stats.get(k) for k in DEADLINE_KEYS}
    return out


def recorder_counts(bag: Path) -> dict:
    """The recorder's per-topic counts and sequence gaps from <bag>.counts.json (if written)."""
    path = Path(str(bag) + '.counts.json')
    if not path.exists():
        return {'recorder_counts': None}
    c = json.loads(path.read_text())
    return {
        'recorder_counts': c.get('counts'),
        'recorder_total': c.get('total'),
        'recorder_sequence_gaps': c.get('sequence_gaps'),
        'recorder_head_missing': c.get('head_missing'),
    }


OUTCOME_TAGS = {'died': 'DIED', 'stalled': 'STALLED', 'interrupted': 'INTERRUPTED'}


def one_line(s: dict) -> str:
    """The run in one line, tagged by its outcome: the first fault (a node died, a stall, an
    interruption) before a fall, then [FELL], [NOT REALISED] (`scenario_problem`) or [ok];
    the node that died or went silent (`hung_node`) is named."""
    state = OUTCOME_TAGS.get(s.get('outcome')) or (
        'FELL' if s.get('fell') else 'NOT REALISED' if s.get('scenario_problem') else 'ok'
    )
    if s.get('dead_nodes'):
        state += ': ' + ', '.join(s['dead_nodes'])
    elif s.get('hung_node'):
        state += ': ' + s['hung_node'] + ' silent'
    return (
        f'[{state}] {s.get("scenario")}: sim {s.get("sim_time_s", 0):.1f} s, '
        f'wall {s.get("wall_time_s", 0):.1f} s (RTF {s.get("real_time_factor", 0):.2f}), '
        f'distance {s.get("distance_m", 0):.2f} m, mean speed {s.get("mean_speed_mps", 0):.2f}'
        f' m/s (cmd {s.get("speed_command_mps", 0):.2f}), touchdowns {s.get("touchdowns", 0)}, '
        f'TSC solve median/p99 {s.get("tsc_solve_time_median_us", math.nan):.0f}/'
        f'{s.get("tsc_solve_time_p99_us", math.nan):.0f} us, QP failures '
        f'{s.get("qp_failures", "n/a")}'
        + _stepping_line(s)
        + _refused_line(s)
        + _downstep_line(s.get('downstep'))
    )


def _refused_line(s: dict) -> str:
    """'; 3400 commands of 1 publisher off the run channel ignored; events: 1 accepted, 2
    rejected', each part only when there is something to say. The publishers are the bridge's
    count (it names them from the ROS graph and reads none of their messages); the commands
    are the recorder's (the bag's /cassie/torque_command and other runs' channel topics)."""
    bridge = s.get('bridge') or {}
    out = ''
    publishers = bridge.get('unpaired_publishers', 0)
    if publishers:
        own = bridge.get('command_channel')
        counts = s.get('recorder_counts') or {}
        n = sum(
            v
            for t, v in counts.items()
            if t != own and (t == UNPAIRED_TOPIC or t.startswith(UNPAIRED_TOPIC + '/'))
        )
        out += f'; {n} commands of {publishers} publisher(s) off the run channel ignored'
    accepted, rejected = bridge.get('events_accepted', 0), bridge.get('events_rejected', 0)
    if accepted or rejected:
        out += f'; events: {accepted} accepted, {rejected} rejected'
    return out


def _stepping_line(s: dict) -> str:
    """'; realtime: 99.95 % of ticks on time (3 of 6000 missed, worst lateness 1.20 ms)'; for a
    realtime run without the bridge's statistics, that the books are missing."""
    if 'bridge' not in s:
        return ''
    bridge = s['bridge']
    if bridge is None:
        return '; bridge statistics missing (deadlines unknown)'
    if bridge.get('mode') != 'realtime':
        return ''
    d = s.get('deadlines') or {}
    if not d.get('deadline_ticks'):
        return '; realtime: no tick stepped on the wall clock'
    return (
        f'; realtime: {100.0 * d["on_time_fraction"]:.2f} % of ticks on time '
        f'({d["missed_ticks"]} of {d["deadline_ticks"]} missed, worst lateness '
        f'{d["worst_lateness_ms"]:.2f} ms)'
    )


def _downstep_line(d: dict | None) -> str:
    if not d or not d.get('present'):
        return ''
    out = f'; downstep {d["kind"]} {100 * d["depth_m"]:.1f} cm'
    met = d.get('met')
    if not met:
        return out + ' NOT MET'
    out += f' met at x {met["x_m"]:.2f} m t {met["t_s"]:.2f} s'
    if 'pelvis_drop_m' in d:
        out += f', pelvis down {100 * d["pelvis_drop_m"]:.1f} cm'
    det = d.get('detection')
    if det:
        out += (
            f', detected {1000 * det["dt_before_touchdown_s"]:.0f} ms before touchdown at '
            f'{100 * det["foot_below_expected_m"]:.1f} cm below expected'
        )
    pk, lp = d.get('grf_impact_peak'), d.get('grf_loading_peak')
    if pk:
        out += f', impact GRF {pk["fz_n"]:.0f} N ({1000 * pk["window_s"]:.0f} ms)'
    if lp:
        out += f', loading GRF {lp["fz_n"]:.0f} N ({lp["window_s"]:g} s)'
    out += f', {d.get("distance_past_section_m", math.nan):.2f} m past it'
    return out
