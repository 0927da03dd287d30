"""The run script's exit code: one per outcome, the first fault first (no graph is run)."""

from downstep_tools import run


def test_every_outcome_has_its_code():
    assert run.exit_code('done', fell=False) == 0
    assert run.exit_code('done', fell=True) == 3
    assert run.exit_code('fell', fell=True) == 3
    assert run.exit_code('fell', fell=False) == 3  # the monitor saw the fall
    assert run.exit_code('error', fell=False) == 1
    assert run.exit_code('stalled', fell=False) == 4
    assert run.exit_code('interrupted', fell=False) == 130


def test_a_node_that_died_before_the_fall_is_the_fault():
    # the robot collapses once its controller is gone: the summary says fell, the code says died
    assert run.exit_code('died', fell=True) == 4
    assert run.exit_code('interrupted', fell=True) == 130


def test_help_lists_the_exit_codes(capsys):
    try:
        run.parse_args(['--help'])
    except SystemExit:
        pass
    text = ' '.join(capsys.readouterr().out.split())
    for code in run.EXIT_CODES:
        assert f'{code} ' in text
    assert 'a node died' in text and 'interrupted' in text


def test_a_scenario_not_realised_is_5_unless_a_fault_came_first():
    why = 'no foot met the lowered section before the run ended'
    assert run.exit_code('done', fell=False, scenario_problem=why) == 5
    assert run.exit_code('done', fell=True, scenario_problem=why) == 3  # the fall says more
    assert run.exit_code('died', fell=False, scenario_problem=why) == 4
    assert run.exit_code('interrupted', fell=False, scenario_problem=why) == 130
    assert run.exit_code('done', fell=False, scenario_problem=None) == 0
