"""The run summary's stepping figures: the bridge's statistics file, realtime's deadline books."""

import json

from cassie_mujoco_bridge.deadlines import DeadlineBook
from cassie_mujoco_bridge.run_stats import RunStats
from downstep_tools import summary

DT = 0.0005


def write_realtime_stats(path, misses: int) -> None:
    """A realtime run's statistics as the bridge writes them: 100 ticks, `misses` of them
    stepped with the previous command (the command of their state came too late)."""
    book = DeadlineBook(DT)
    for k in range(100):
        due = 1.0 + k * DT
        book.step(k, k - 1 if k < misses else k, due, due + 0.1 * DT)
    stats = RunStats(str(path), 'realtime', 0, {'late_ticks': misses}, book)
    stats.write(100, 100 * DT, DT)


def test_realtime_summary_reports_the_deadline_books(tmp_path):
    path = tmp_path / 'bridge_stats.json'
    write_realtime_stats(path, misses=3)
    figures = summary.stepping_figures(path)
    d = figures['deadlines']
    assert d['deadline_ticks'] == 100 and d['missed_ticks'] == 3 and d['on_time_ticks'] == 97
    assert d['on_time_fraction'] == 0.97
    # each late command was applied at the next tick's step, 0.1 dt after its deadline
    assert abs(d['worst_lateness_ms'] - 0.1 * DT * 1e3) < 1e-9
    line = summary._stepping_line(figures)
    assert '97.00 % of ticks on time (3 of 100 missed' in line
    assert json.loads(path.read_text())['late_ticks'] == 3


def test_a_missing_statistics_file_is_said_not_hidden(tmp_path):
    figures = summary.stepping_figures(tmp_path / 'none.json')
    assert figures['bridge'] is None
    assert 'bridge statistics missing' in summary._stepping_line(figures)


def test_lockstep_summary_has_no_deadline_books(tmp_path):
    path = tmp_path / 'lockstep.json'
    RunStats(str(path), 'lockstep', 1, {'planner_waits': 4}, None, True).write(10, 0.005, DT)
    figures = summary.stepping_figures(path)
    assert 'deadlines' not in figures and figures['bridge']['wait_for_planner'] is True
    assert summary._stepping_line(figures) == ''


def test_one_line_names_the_first_fault():
    base = {'scenario': 'flat', 'fell': False}
    assert summary.one_line({**base, 'outcome': 'done'}).startswith('[ok] flat')
    assert summary.one_line({**base, 'fell': True, 'outcome': 'fell'}).startswith('[FELL]')
    died = {**base, 'fell': True, 'outcome': 'died', 'dead_nodes': ['controller']}
    assert summary.one_line(died).startswith('[DIED: controller] flat')
    assert summary.one_line({**base, 'outcome': 'interrupted'}).startswith('[INTERRUPTED]')


def test_one_line_says_what_the_bridge_refused():
    base = {'scenario': 'flat', 'fell': False, 'outcome': 'done'}
    quiet = {'unpaired_publishers': 0, 'events_accepted': 0, 'events_rejected': 0}
    assert 'ignored' not in summary.one_line({**base, 'bridge': quiet})
    assert 'events' not in summary.one_line({**base, 'bridge': quiet})
    own = '/cassie/torque_command/run_00000000000000aa'
    loud = {
        'unpaired_publishers': 2,
        'events_accepted': 1,
        'events_rejected': 2,
        'command_channel': own,
    }
    counts = {
        own: 5000,
        '/cassie/torque_command': 120,
        '/cassie/torque_command/run_00000000000000bb': 3,
        '/cassie/state': 5000,
    }
    line = summary.one_line({**base, 'bridge': loud, 'recorder_counts': counts})
    assert '; 123 commands of 2 publisher(s) off the run channel ignored' in line
    assert '; events: 1 accepted, 2 rejected' in line


def _downstep_run(**over):
    met = {'t_s': 5.1, 'x_m': 2.4, 'leg': 'left', 'foot_z_m': -0.05, 'floor_reached': True}
    s = {
        'scenario': 'unplanned',
        'fell': False,
        'events': [{'t_s': 5.0, 'accepted': True, 'reason': 'section at x 2.20-2.80 m'}],
        'downstep': {'present': True, 'kind': 'unplanned', 'depth_m': 0.1, 'met': met},
    }
    s.update(over)
    return s


def test_scenario_problem_names_what_was_not_realised():
    assert summary.scenario_problem(_downstep_run()) is None
    assert summary.scenario_problem({'scenario': 'flat'}) is None
    rejected = _downstep_run(
        events=[{'t_s': 5.0, 'accepted': False, 'reason': 'length 0.1 m below 0.25 m'}]
    )
    assert 'rejected' in summary.scenario_problem(rejected)
    assert 'length 0.1 m below 0.25 m' in summary.scenario_problem(rejected)
    absent = _downstep_run(downstep={'present': False})
    assert 'no lowered section' in summary.scenario_problem(absent)
    not_met = _downstep_run(downstep={'present': True, 'met': None})
    assert 'no foot met' in summary.scenario_problem(not_met)
    bridged = _downstep_run()
    bridged['downstep']['met']['floor_reached'] = False
    assert 'never stood on its floor' in summary.scenario_problem(bridged)
    bridged['scenario_problem'] = summary.scenario_problem(bridged)
    assert summary.one_line(bridged).startswith('[NOT REALISED]')
    assert summary.one_line({**_downstep_run(), 'scenario_problem': None}).startswith('[ok]')
