"""The loop bench without running anything: arguments, the run plan, the nodes' parameters, the
issue table and its met? logic (needs the built workspace: graph's installed parameter files)."""

from pathlib import Path

from downstep_tools import graph
from downstep_tools import loop_bench as lb
import pytest


def _tsc(backend, median, p99, rtf, fell=None):
    return {
        'config': lb.TSC,
        'tsc_backend': backend,
        'controller_tick': {'median_us': median, 'p99_us': p99},
        'real_time_factor': rtf,
        'fell_at_s': fell,
    }


def _graph(config, backend, rtf, **extra):
    return {'config': config, 'tsc_backend': backend, 'stepping_rtf': rtf, **extra}


def _runs():
    """Python misses every target, compiled meets all but composed's RTF and the p99."""
    return [
        _tsc('python', 640.0, 900.0, 0.45),
        _tsc('compiled', 78.0, 260.0, 2.6),
        _graph('separate-pipelined', 'python', 0.40),
        _graph('separate-pipelined', 'compiled', 1.6),
        _graph('composed-pipelined', 'python', 0.42),
        _graph('composed-pipelined', 'compiled', 1.9),
        _graph(
            'separate-realtime',
            'python',
            0.96,
            on_time_fraction=0.0,
            missed_ticks=120000,
            worst_lateness_ms=61.0,
        ),
        _graph(
            'separate-realtime',
            'compiled',
            1.0,
            on_time_fraction=0.9995,
            missed_ticks=60,
            worst_lateness_ms=1.25,
        ),
    ]


def test_defaults_keep_the_lockstep_configs_and_issue_table_sets_its_own():
    a = lb.parse_args([])
    assert not a.issue_table and a.configs == lb.LOCKSTEP_CONFIGS
    assert a.duration == 3.0 and a.realtime_duration == 3.0 and a.tsc_backends is None
    a = lb.parse_args(['--configs', 'separate-realtime', '--duration', '60', '--record'])
    assert a.configs == ['separate-realtime'] and a.record and a.realtime_duration == 60.0
    a = lb.parse_args(['--issue-table'])
    assert a.duration == 20.0 and a.realtime_duration == 60.0
    assert a.walk == 0.6 and a.record and a.tsc_backends == ['python', 'compiled']
    a = lb.parse_args(['--issue-table', '--duration', '4', '--realtime-duration', '6'])
    assert (a.duration, a.realtime_duration) == (4.0, 6.0)
    a = lb.parse_args(['--issue-table', '--tsc-backends', 'compiled', '--json', 'x.json'])
    assert a.tsc_backends == ['compiled'] and a.json == Path('x.json')


@pytest.mark.parametrize(
    'argv',
    [
        ['--issue-table', '--configs', 'composed-strict'],
        ['--issue-table', '--walk', '0.3'],
        ['--issue-table', '--record'],
        ['--issue-table', '--no-tsc-split'],
        ['--duration', '0'],
        ['--issue-table', '--realtime-duration', '-1'],
        ['--repeats', '0'],
        ['--tsc-backends', 'python', 'python'],
        ['--tsc-backends', 'fortran'],
    ],
)
def test_bad_arguments_are_refused(argv, capsys):
    with pytest.raises(SystemExit) as e:
        lb.parse_args(argv)
    assert e.value.code == 2
    assert 'error' in capsys.readouterr().err


def test_issue_plan_interleaves_the_backends_per_figure():
    a = lb.parse_args(['--issue-table', '--repeats', '2'])
    runs = lb.plan(a)
    assert len(runs) == 2 * len(lb.ISSUE_CONFIGS) * 2
    first = runs[:8]
    assert [c for _, c, _ in first] == [c for c in lb.ISSUE_CONFIGS for _ in range(2)]
    assert [b for _, _, b in first] == ['python', 'compiled'] * 4
    assert [b for _, _, b in runs[8:]] == ['compiled', 'python'] * 4  # reversed on repeat 1
    assert {r for r, _, _ in runs[8:]} == {1}
    assert lb.run_duration(a, 'separate-realtime') == 60.0
    assert lb.run_duration(a, 'composed-pipelined') == lb.run_duration(a, lb.TSC) == 20.0
    legacy = lb.plan(lb.parse_args(['--configs', 'separate-strict', 'composed-strict']))
    assert legacy == [(0, 'separate-strict', None), (0, 'composed-strict', None)]


def test_node_params_take_the_run_parameters_of_every_node(tmp_path):
    a = lb.parse_args(['--issue-table', '--duration', '4', '--realtime-duration', '6'])
    p = lb.node_params(a, tmp_path / 's.json', None, 'python')
    for node, run in graph.RUN_PARAMS.items():
        assert run.items() <= p[node].items(), node
    assert p['bridge_node']['mode'] == 'realtime' and p['bridge_node']['max_sim_time_s'] == 6.0
    assert p['planner_node']['vx_mps'] == 0.6 and p['planner_node']['t_walk_start_s'] == 1.5
    assert p['controller_node']['tsc_backend'] == 'python'
    p = lb.node_params(a, tmp_path / 's.json', 1)
    assert p['bridge_node']['mode'] == 'lockstep' and p['bridge_node']['max_sim_time_s'] == 4.0
    assert p['bridge_node']['command_latency_ticks'] == 1
    assert 'tsc_backend' not in p['controller_node']
    standing = lb.node_params(lb.parse_args([]), tmp_path / 's.json', 0)
    assert standing['planner_node']['vx_mps'] == 0.0
    assert standing['planner_node']['t_walk_start_s'] >= 1e9


def test_met_compares_with_the_target_and_a_missing_value_fails():
    assert lb.met('<=', 150.0, 150.0) and not lb.met('<=', 150.1, 150.0)
    assert lb.met('>=', 2.5, 2.5) and not lb.met('>=', 2.49, 2.5)
    assert lb.met('>=', None, 1.0) is False and lb.met('<=', float('nan'), 1.0) is False
    assert lb.met(None, 3.0, None) is None
    with pytest.raises(ValueError):
        lb.met('<', 1.0, 2.0)


def test_issue_rows_give_each_figure_per_backend():
    rows = {r['figure']: r for r in lb.issue_rows(_runs(), ['python', 'compiled'])}
    assert [f.label for f in lb.FIGURES] == list(rows)
    median, p99, one, sep, comp, on_time, missed, worst = rows.values()
    assert median['values'] == {'python': 640.0, 'compiled': 78.0}
    assert median['met'] == {'python': False, 'compiled': True} and median['target'] == '<= 150'
    assert p99['met'] == {'python': False, 'compiled': False}
    assert one['met'] == {'python': False, 'compiled': True} and one['target'] == '>= 2.5'
    assert sep['met'] == {'python': False, 'compiled': True}
    assert comp['met'] == {'python': False, 'compiled': False}
    assert on_time['values'] == {'python': 0.0, 'compiled': pytest.approx(99.95)}
    assert on_time['met'] == {'python': False, 'compiled': True}
    assert on_time['target'] == '>= 99.9'
    assert missed['values']['python'] == 120000 and missed['met']['python'] is None
    assert worst['values']['compiled'] == 1.25 and worst['target'] is None


def test_issue_rows_take_the_median_over_repeats_and_note_errors_and_falls():
    runs = [
        _tsc('compiled', 70.0, 200.0, 2.0),
        _tsc('compiled', 90.0, 240.0, 3.0, fell=5.0),
        _tsc('compiled', 80.0, 220.0, 2.7),
        _graph('separate-pipelined', 'compiled', None, error='no bridge statistics'),
    ]
    rows = lb.issue_rows(runs, ['compiled'])
    assert rows[0]['values']['compiled'] == 80.0 and rows[0]['notes']['compiled'] == 'fell'
    assert rows[2]['values']['compiled'] == 2.7 and rows[2]['met']['compiled'] is True
    assert rows[3]['values']['compiled'] is None and rows[3]['notes']['compiled'] == 'error'
    assert rows[3]['met']['compiled'] is False
    assert rows[4]['notes']['compiled'] == 'not run' and rows[4]['met']['compiled'] is False


def test_issue_table_text_has_the_columns_and_one_met_per_backend():
    text = lb.issue_table(_runs(), ['python', 'compiled'])
    lines = text.splitlines()
    head = [c.strip() for c in lines[0].split('|')]
    assert head == ['figure', 'python', 'compiled', 'target', 'met? (python/compiled)']
    assert len(lines) == 2 + len(lb.FIGURES)
    cells = {ln.split('|')[0].strip(): [c.strip() for c in ln.split('|')[1:]] for ln in lines[2:]}
    assert cells['1 TSC tick median, walking 0.6 m/s [us]'] == ['640', '78', '<= 150', 'no/yes']
    assert cells['4 graph composed, pipelined, rec: RTF'] == ['0.42', '1.90', '>= 2', 'no/no']
    assert cells['5 realtime, separate, rec: on time [%]'][1:] == ['99.95', '>= 99.9', 'no/yes']
    assert cells['5   missed ticks'] == ['120000', '60', '', '']
