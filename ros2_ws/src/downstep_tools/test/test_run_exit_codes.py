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
