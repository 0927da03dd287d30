"""The whole graph on flat ground, through the run script: Cassie stands, and Cassie walks.

Claims, judged from the bag (the bridge's ground truth, never the controller's belief):
- `scripts/run_downstep.sh --scenario flat --stand --duration 5 --bag B` exits 0; after the
  release the pelvis stays above 0.85 m and both feet are in contact all the time;
- `--scenario flat --speed 0.5 --duration 10` exits 0 and walks: forward distance, pelvis above
  0.85 m, touchdowns alternating left/right at about one per step.
Each run is about 1 to 2 minutes of wall time on this machine (the controller's tick is the
budget), hence `slow`.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess

from downstep_planner.params import PlannerParams
from downstep_tools import gait, series
from downstep_tools import summary as run_summary
from downstep_tools.paths import REPO_ROOT as ROOT
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

RELEASE_S = 1.0  # run_downstep's default --release-after [s]
WALK_START_S = 2.0  # run_downstep's default --walk-start [s]
T_STEP_S = gait.step_period_s(PlannerParams())  # the planner's step: t_ssp_s + t_dsp_s [s]


def run_downstep(ros_env: dict, domain: int, bag: Path, *args: str, timeout: float = 900.0):
    cmd = [
        'bash',
        str(ROOT / 'scripts' / 'run_downstep.sh'),
        '--scenario',
        'flat',
        '--domain-id',
        str(domain),
        '--bag',
        str(bag),
        '--no-plots',  # the figures are test_downsteps.py's (test_run_reports_its_figures)
        *args,
    ]
    res = subprocess.run(
        cmd, capture_output=True, text=True, timeout=timeout, env=ros_env, cwd=ROOT
    )
    logs = bag.parent / f'{bag.stem}-logs'
    tails = (
        ''.join(
            f'\n--- {p.name}\n' + '\n'.join(p.read_text(errors='replace').splitlines()[-15:])
            for p in sorted(logs.glob('*.log'))
        )
        if logs.is_dir()
        else ''
    )
    return res, f'$ {" ".join(cmd)}\nrc {res.returncode}\n{res.stdout}\n{res.stderr}{tails}'


def read_bag(bag: Path) -> dict:
    topics = {
        '/cassie/odom',
        '/cassie/state/low_rate',
        '/cassie/foot_wrench/left',
        '/cassie/foot_wrench/right',
    }
    d = run_summary.read_topics(bag, topics)
    for t in topics:
        assert d.get(t), f'no {t} in the bag'
    odom = d['/cassie/odom']
    low = d['/cassie/state/low_rate']
    out = dict(
        t_odom=np.array([series.stamp_s(m) for _, m in odom]),
        p_pelvis=np.array(
            [
                [m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]
                for _, m in odom
            ]
        ),
        t_low=np.array([series.stamp_s(m) for _, m in low]),
        contact=np.array([[m.left_contact, m.right_contact] for _, m in low]),
    )
    for side in ('left', 'right'):
        w = d[f'/cassie/foot_wrench/{side}']
        out[f't_{side}'] = np.array([series.stamp_s(m) for _, m in w])
        out[f'fz_{side}'] = np.array([m.wrench.force.z for _, m in w])
    return out


def test_stands_5_s_after_release(ros_env, ros_domain, tmp_path):
    bag = tmp_path / 'stand.mcap'
    res, report = run_downstep(ros_env, ros_domain, bag, '--stand', '--duration', '5')
    assert res.returncode == 0, report
    summary = json.loads(bag.with_suffix('.json').read_text())
    assert not summary['fell'] and summary['sim_time_s'] >= RELEASE_S + 5.0 - 0.01, report
    b = read_bag(bag)
    after = b['t_odom'] > RELEASE_S
    assert b['t_odom'].max() >= RELEASE_S + 5.0 - 0.01
    z = b['p_pelvis'][after, 2]
    assert z.min() > 0.85, f'pelvis down to {z.min():.3f} m'
    low_after = b['t_low'] > RELEASE_S
    assert low_after.sum() >= 900  # 200 Hz over 5 s
    assert b['contact'][low_after].all(), 'a foot left the ground while standing'
    for side in ('left', 'right'):
        fz = b[f'fz_{side}'][b[f't_{side}'] > RELEASE_S]
        assert fz.min() > series.CONTACT_FZ_N, f'{side} foot unloaded ({fz.min():.1f} N)'
    # the pelvis did not drift away while standing
    xy = b['p_pelvis'][after, :2]
    assert np.abs(xy - xy[0]).max() < 0.1


def test_walks_10_s_at_half_a_metre_per_second(ros_env, ros_domain, tmp_path):
    bag = tmp_path / 'walk.mcap'
    v, duration = 0.5, 10.0
    res, report = run_downstep(
        ros_env, ros_domain, bag, '--speed', str(v), '--duration', str(duration)
    )
    assert res.returncode == 0, report
    b = read_bag(bag)
    t, p = b['t_odom'], b['p_pelvis']
    assert t.max() >= WALK_START_S + duration - 0.01
    after = t > RELEASE_S
    assert p[after, 2].min() > 0.85, f'pelvis down to {p[after, 2].min():.3f} m'
    walking = t >= WALK_START_S
    distance = p[walking, 0][-1] - p[walking, 0][0]
    # the planner ramps the speed up at 0.5 m/s^2: at least 60% of v over the run
    assert distance > 0.6 * v * duration, f'walked {distance:.2f} m'
    assert abs(p[walking, 1][-1] - p[walking, 1][0]) < 0.5, 'lateral drift'
    events = []
    for side in ('left', 'right'):
        t_side = b[f't_{side}']
        events += [(t_side[i], side) for i in series.touchdowns(t_side, b[f'fz_{side}'])]
    events.sort()
    n_steps = duration / T_STEP_S
    assert len(events) >= 0.8 * n_steps, f'{len(events)} touchdowns in {duration} s'
    sides = [s for _, s in events]
    assert all(a != c for a, c in zip(sides, sides[1:], strict=False)), (
        f'touchdowns do not alternate: {sides}'
    )
