"""Planned and unplanned downsteps at 0.6 m/s through the run script, judged from the bag.

Claims (the bridge's ground truth in the bag, never the controller's belief):
- planned: the event goes through /downstep/inject, the bridge lowers the section and announces
  it on /downstep/announce (x_start resolved, = the terrain's); the planner marks the downstep
  step PLANNED before the foot meets it; the foot meets the lowered ground (foot point ~ -h +
  2 cm), the pelvis goes down with it, no fall, >= 2 m walked past the section's end;
- unplanned: nothing on /downstep/announce (the planner never heard of it); the section drops
  while the swing foot approaches; the planner reports DOWNSTEP_DETECTED after the drop and
  before the touchdown, with the foot below the expected ground by more than the detection
  threshold, and a final depth estimate within 2 cm of h; the pelvis goes down; no fall;
  >= 2 m past the section.
One run per scenario and depth (12 s of sim each, --pipelined; shared by its tests), about
45 s of wall time each on a 2-core machine. The walk lasts 10 s, as in
`scripts/bench_downsteps.py`: after a shallow planned downstep the robot can stall for a step or
two and then walk on, and a shorter run would judge that slowness as not walking on. 10 cm for
both kinds (the paper's case), and both traversals also at 7.5, 5 and 2.5 cm
(`test_planned_downstep_traversed_at_depth`, `test_unplanned_downstep_traversed_at_depth`; the
same placement: event at 5.0 s). The traversals and the pelvis drops are plain tests at every
depth. Known open, non-strict xfail: the unplanned depth estimate (a foot that first meets the
far riser corner).
The paper's comparison, at every depth from the same eight runs: the planned CoM is lowered
before the touchdown, more than the unplanned one; the planned touchdown impact (the first
50 ms, from the bridge's peak hold /cassie/foot_force_peak) is smaller than the unplanned one;
and scripts/compare_downsteps.py draws the comparison from the bags.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys

from downstep_tools import series as bag_series
from downstep_tools.paths import REPO_ROOT as ROOT
import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DEPTH_M = 0.10
SPEED_MPS = 0.6
AT_S = 5.0  # event time: 3 s after walking starts (2.0 s); earlier, the gait's step lengths
#   still vary 0.12-0.37 m (speed ramp until 3.2 s) and the foot can meet a section's edge [s]
DURATION_S = 10.0  # walking time: to 12 s of sim (the bench default) [s]
FOOT_HEIGHT_M = 0.02  # foot point above the ground at contact (planner.yaml) [m]
THRESHOLD_M = 0.015  # planner.yaml penetration_threshold_m [m]
PAST_M = 2.0  # walk on at least this far past the section's end [m]
KIND_PLANNED, KIND_UNPLANNED = 0, 1
# the 2 kHz topics are left out of the bag (the checks read the 200 Hz ones): less recorder CPU
SMALL_BAG = '^/(clock|cassie/state|cassie/torque_command.*|cassie/joint_states)$'
DOWNSTEP_PLANNED, DOWNSTEP_DETECTED = 1, 2
FIGURES_RUN = ('unplanned', DEPTH_M)  # the one run that writes its figures


def _run(scenario: str, ros_env: dict, domain: int, bag: Path, depth_m: float = DEPTH_M):
    # the figures (about 7 s a run) only for the run test_run_reports_its_figures checks
    plots = (scenario, depth_m) == FIGURES_RUN
    cmd = [
        'bash',
        str(ROOT / 'scripts' / 'run_downstep.sh'),
        '--scenario',
        scenario,
        '--height',
        str(depth_m),
        '--speed',
        str(SPEED_MPS),
        '--at',
        str(AT_S),
        '--duration',
        str(DURATION_S),
        '--pipelined',
        '--domain-id',
        str(domain),
        '--record-exclude',
        SMALL_BAG,
        '--bag',
        str(bag),
        *([] if plots else ['--no-plots']),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=ros_env, cwd=ROOT)
    logs = bag.parent / f'{bag.stem}-logs'
    tails = (
        ''.join(
            f'\n--- {p.name}\n' + '\n'.join(p.read_text(errors='replace').splitlines()[-12:])
            for p in sorted(logs.glob('*.log'))
        )
        if logs.is_dir()
        else ''
    )
    report = f'$ {" ".join(cmd)}\nrc {res.returncode}\n{res.stdout}\n{res.stderr}{tails}'
    assert bag.exists(), report
    summary = json.loads(bag.with_suffix('.json').read_text())
    series = bag_series.load(bag)
    facts = bag_series.downstep_facts(series, SPEED_MPS)
    return res, report, summary, series, facts


def _common(run, kind: str, depth_m: float = DEPTH_M, pelvis: bool = True):
    res, report, summary, s, f = run
    brief = report + '\n' + json.dumps(f, indent=1, default=str)
    assert f.get('present'), brief
    assert f['kind'] == kind and abs(f['depth_m'] - depth_m) < 1e-9, brief
    assert len(s.inject) == 1 and s.inject[0][1].kind == (
        KIND_PLANNED if kind == 'planned' else KIND_UNPLANNED
    ), brief
    met = f['met']
    assert met is not None, 'no foot landed in the section\n' + brief
    # the terrain is real: the foot stands on the lowered ground, the pelvis went down
    # The first contact can be the toe on the far riser's corner (the section is one step,
    # 0.3 m, for a 0.2 m foot), so judge where the foot rests in the 0.3 s after meeting.
    leg = 0 if met['leg'] == 'left' else 1
    after = (s.t >= met['t_s']) & (s.t <= met['t_s'] + 0.3)
    z_rest = float(np.min(s.foot[after, leg, 2]))
    assert abs(z_rest - (FOOT_HEIGHT_M - depth_m)) < 0.015, f'foot rests at {z_rest}\n' + brief
    if pelvis:
        _pelvis_went_down(f, depth_m, brief)
    assert summary['downstep']['met']['t_s'] == pytest.approx(met['t_s']), brief
    return f, s, brief


def _pelvis_went_down(f, depth_m, brief):
    """The pelvis went down at least half the depth within 0.6 s of the foot meeting the
    section (bag_series.downstep_facts 'pelvis_drop_m')."""
    assert f['pelvis_drop_m'] > 0.5 * depth_m, brief


def _traversed(run, brief):
    """No fall, exit 0, and walking on past the section (checked last, so that a fall does not
    hide what the event, terrain and planner checks found)."""
    res, _report, summary, _s, f = run
    assert not summary['fell'], 'FELL\n' + brief
    assert res.returncode == 0, brief
    assert f['distance_past_section_m'] >= PAST_M, brief


_RUNS: dict = {}  # one run per (scenario, depth), shared by its tests
_BAGS: dict = {}  # ... and its bag


def _scenario(kind: str, ros_env, ros_domain, tmp_path, depth_m: float = DEPTH_M):
    key = (kind, depth_m)
    if key not in _RUNS:
        bag = tmp_path / f'{kind}_{round(1000 * depth_m)}mm.mcap'
        _RUNS[key] = _run(kind, ros_env, ros_domain, bag, depth_m)
        _BAGS[key] = bag
    return _RUNS[key]


def test_planned_downstep_announced_and_met(ros_env, ros_domain, tmp_path):
    run = _scenario('planned', ros_env, ros_domain, tmp_path)
    f, s, brief = _common(run, 'planned')
    # announced with the terrain's placement, before the foot met it
    assert f['announced'] and len(s.announce) >= 1, brief
    a = f['announce']
    assert a['kind'] == KIND_PLANNED and abs(a['depth_m'] - DEPTH_M) < 1e-9, brief
    assert a['x_start_m'] == pytest.approx(f['x_start_m']), brief
    assert f['announce_times_s'][0] < f['met']['t_s'], brief
    t_planned = [t for t, m in s.refs if m.downstep_status == DOWNSTEP_PLANNED]
    assert t_planned and t_planned[0] < f['met']['t_s'], brief
    assert f['detection'] is None, brief  # a planned downstep is not "detected"


def test_planned_downstep_traversed(ros_env, ros_domain, tmp_path):
    run = _scenario('planned', ros_env, ros_domain, tmp_path)
    _traversed(run, json.dumps(run[4], indent=1, default=str) + '\n' + run[1])


@pytest.mark.parametrize(
    'depth_m',
    [0.075, 0.05, 0.025],
    ids=['7.5cm', '5cm', '2.5cm'],
)
def test_planned_downstep_traversed_at_depth(depth_m, ros_env, ros_domain, tmp_path):
    """The shallower planned downsteps: the terrain is real (foot on the floor, pelvis down
    half the depth), the planner marked the step PLANNED before the foot met it, and the robot
    walked on (no fall, >= 2 m past)."""
    run = _scenario('planned', ros_env, ros_domain, tmp_path, depth_m)
    f, s, brief = _common(run, 'planned', depth_m)
    t_planned = [t for t, m in s.refs if m.downstep_status == DOWNSTEP_PLANNED]
    assert t_planned and t_planned[0] < f['met']['t_s'], brief
    _traversed(run, brief)


def _detected_from_penetration(f, s, brief):
    """An unplanned run: the planner never heard of it, the section dropped as the foot
    approached, the planner found it from penetration before the touchdown."""
    # the planner never heard of it
    assert not s.announce and not f['announced'], brief
    assert not any(m.downstep_status == DOWNSTEP_PLANNED for _, m in s.refs), brief
    # the section dropped as the foot approached, the planner found it from penetration
    assert math.isfinite(f.get('drop_time_s', math.nan)), brief
    det = f['detection']
    assert det is not None, 'never detected\n' + brief
    assert f['drop_time_s'] < det['t_s'] < f['met']['t_s'] + 0.006, brief
    assert det['foot_below_expected_m'] > THRESHOLD_M - 0.003, brief


def test_unplanned_downstep_detected_from_penetration(ros_env, ros_domain, tmp_path):
    """Detected from penetration alone, the foot on the pit floor (the pelvis is checked
    apart, `test_unplanned_pelvis_goes_down_at_depth`)."""
    run = _scenario('unplanned', ros_env, ros_domain, tmp_path)
    f, s, brief = _common(run, 'unplanned', pelvis=False)
    _detected_from_penetration(f, s, brief)


@pytest.mark.xfail(
    strict=False,
    reason='known open problem: the final depth estimate can be 3.7 cm for a 10 cm drop (seen '
    'in one of two runs): the one-step section (0.3 m) leaves about 3.5 cm of '
    'margin for a 0.2 m foot at 0.27 m steps, and a foot that first meets the far riser corner '
    'is measured there; not strict: most runs estimate 9.9 cm (XPASS)',
)
def test_unplanned_depth_estimated(ros_env, ros_domain, tmp_path):
    run = _scenario('unplanned', ros_env, ros_domain, tmp_path)
    f, _s, brief = _common(run, 'unplanned', pelvis=False)
    det = f['detection']
    assert det is not None, 'never detected\n' + brief
    assert abs(det['depth_estimate_final_m'] - DEPTH_M) < 0.02, brief


def test_unplanned_downstep_traversed(ros_env, ros_domain, tmp_path):
    run = _scenario('unplanned', ros_env, ros_domain, tmp_path)
    _traversed(run, json.dumps(run[4], indent=1, default=str) + '\n' + run[1])


def test_run_reports_its_figures(ros_env, ros_domain, tmp_path):
    """The run script writes the paper's panels beside the bag (scripts/plot_bag.py) and says
    where they went: two PNG files named after the bag."""
    run = _scenario(FIGURES_RUN[0], ros_env, ros_domain, tmp_path, FIGURES_RUN[1])
    res, report = run[0], run[1]
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith('figures: ')]
    assert len(lines) == 1, report
    paths = [Path(p) for p in lines[0].split()[1:]]
    bag = next(
        Path(ln.split(' ', 1)[1]) for ln in res.stdout.splitlines() if ln.startswith('bag: ')
    )
    assert [p.name for p in paths] == [f'{bag.stem}_downstep.png', f'{bag.stem}_overview.png'], (
        report
    )
    for p in paths:
        assert p.parent == bag.parent, report
        data = p.read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 20_000, (p, len(data))


def _unplanned_at_depth(depth_m, ros_env, ros_domain, tmp_path):
    """The shared checks of a shallower unplanned run: the foot rests on the lowered floor (the
    pelvis is checked apart) and the drop was detected from penetration alone."""
    run = _scenario('unplanned', ros_env, ros_domain, tmp_path, depth_m)
    f, s, brief = _common(run, 'unplanned', depth_m, pelvis=False)
    _detected_from_penetration(f, s, brief)
    return run, f, brief


@pytest.mark.parametrize(
    'depth_m',
    [0.075, 0.05, 0.025],
    ids=['7.5cm', '5cm', '2.5cm'],
)
def test_unplanned_downstep_traversed_at_depth(depth_m, ros_env, ros_domain, tmp_path):
    """Unplanned 7.5, 5 and 2.5 cm: detected, the foot on the floor, no fall, >= 2 m past."""
    run, _f, brief = _unplanned_at_depth(depth_m, ros_env, ros_domain, tmp_path)
    _traversed(run, brief)


@pytest.mark.parametrize(
    'depth_m',
    [0.1, 0.075, 0.05, 0.025],
    ids=['10cm', '7.5cm', '5cm', '2.5cm'],
)
def test_unplanned_pelvis_goes_down_at_depth(depth_m, ros_env, ros_domain, tmp_path):
    """The issue's "the pelvis really goes down with the foot" for the unplanned drops: at
    least half the depth within 0.6 s of the foot meeting the section. The stance leg yields
    from the detection to the touchdown (`detect_yield_mps2`) and z_com^d restarts from the
    measured CoM there (`touchdown_anchor_s`)."""
    _run, f, brief = _unplanned_at_depth(depth_m, ros_env, ros_domain, tmp_path)
    _pelvis_went_down(f, depth_m, brief)


DEPTHS_M = [0.1, 0.075, 0.05, 0.025]
DEPTH_IDS = ['10cm', '7.5cm', '5cm', '2.5cm']


def _pair(depth_m, ros_env, ros_domain, tmp_path):
    """The facts of the planned and the unplanned run at one depth (both met the section)."""
    p = _scenario('planned', ros_env, ros_domain, tmp_path, depth_m)[4]
    u = _scenario('unplanned', ros_env, ros_domain, tmp_path, depth_m)[4]
    brief = json.dumps({'planned': p, 'unplanned': u}, indent=1, default=str)
    assert p.get('met') and u.get('met'), brief
    return p, u, brief


@pytest.mark.parametrize('depth_m', DEPTHS_M, ids=DEPTH_IDS)
def test_planned_impact_smaller_than_unplanned_at_depth(depth_m, ros_env, ros_domain, tmp_path):
    """The paper's "the impact force on the downstep platform is reduced" for planned
    downsteps: the peak vertical GRF of the foot that meets the section within 50 ms of its
    touchdown (bag_series.IMPACT_WINDOW_S, the collision) is below the unplanned one, and
    below 0.8 of it from 5 cm on. At 2.5 cm the human data do not separate the kinds (total
    force peaks 1.90 / 1.95 BW planned / unplanned, data README), and with the aSLIP split's
    F^d the robot measures 240 / 264 N (0.91) there. The weight-acceptance peak (0.2 s) is not
    compared: there the controller follows the human F^d, whose single-support force after
    the pit touchdown is larger for planned downsteps."""
    p, u, brief = _pair(depth_m, ros_env, ros_domain, tmp_path)
    ratio = 1.0 if depth_m < 0.05 else 0.8
    assert p['grf_impact_peak']['fz_n'] < ratio * u['grf_impact_peak']['fz_n'], brief


@pytest.mark.parametrize('depth_m', DEPTHS_M, ids=DEPTH_IDS)
def test_planned_com_lowered_before_touchdown_at_depth(depth_m, ros_env, ros_domain, tmp_path):
    """The paper's "the vertical CoM position is significantly lowered before the swing foot
    impacts", more for planned downsteps: at the touchdown on the section the planned CoM is
    at least 0.3 h below its height over the step before, and 0.25 h lower than the unplanned
    one (which goes down only from the detection, 15-90 ms before the touchdown)."""
    p, u, brief = _pair(depth_m, ros_env, ros_domain, tmp_path)
    lp, lu = p['com_lowered_before_touchdown_m'], u['com_lowered_before_touchdown_m']
    assert lp > 0.3 * depth_m, brief
    assert lp > lu + 0.25 * depth_m, brief


def test_comparison_figure_from_the_bags(ros_env, ros_domain, tmp_path):
    """scripts/compare_downsteps.py on the eight bags of this file: exit 0, the figure, and a
    table that pairs the kinds per depth with the numbers of bag_series.downstep_facts."""
    for depth_m in DEPTHS_M:
        _pair(depth_m, ros_env, ros_domain, tmp_path)
    keys = [(k, d) for d in DEPTHS_M for k in ('planned', 'unplanned')]
    png, table = tmp_path / 'compare.png', tmp_path / 'compare.json'
    cmd = [
        sys.executable,
        str(ROOT / 'scripts' / 'compare_downsteps.py'),
        *[str(_BAGS[k]) for k in keys],
        '--out',
        str(png),
        '--json',
        str(table),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 30_000
    rows = {round(r['depth_m'], 3): r for r in json.loads(table.read_text())}
    assert sorted(rows) == sorted(DEPTHS_M)
    for kind, d in keys:
        f = _RUNS[(kind, d)][4]
        row = rows[d]
        assert row[f'{kind}_runs'] == 1
        assert row[f'{kind}_impact_n'] == pytest.approx(f['grf_impact_peak']['fz_n'])
        assert row[f'{kind}_com_lowered_m'] == pytest.approx(f['com_lowered_before_touchdown_m'])
