"""The graph description: node command lines, the composed parameter document, the gait figures
and the command-line overrides (needs the built workspace: the installed parameter files)."""

from dataclasses import dataclass

from downstep_planner.params import PlannerParams
from downstep_tools import gait, graph
from downstep_tools.params_cli import dataclass_overrides, name_value_overrides
import pytest
import yaml


def _p_values(cmd: list) -> dict:
    """The `-p NAME:=VALUE` pairs of a command line."""
    pairs = [str(cmd[i + 1]) for i, a in enumerate(cmd) if a == '-p']
    return dict(p.split(':=', 1) for p in pairs)


def test_every_node_has_an_installed_executable_and_parameter_file():
    assert list(graph.NODES) == ['bridge_node', 'planner_node', 'controller_node']
    for name in graph.NODES:
        cmd = graph.node_command(name)
        assert cmd[0].is_file() and cmd[0].name == graph.NODES[name].executable
        assert graph.params_file(name).is_file()


def test_node_command_gives_the_file_then_the_overrides():
    cmd = graph.node_command('planner_node', {'vx_mps': 0.6, 'use_sim_time': True})
    i = cmd.index('--params-file')
    assert cmd[i + 1] == str(graph.params_file('planner_node'))
    assert _p_values(cmd) == {'vx_mps': '0.6', 'use_sim_time': 'true'}
    # every node, the controller included, gets its own ROS parameter file
    ctl = graph.node_command('controller_node', {'kp_com_z': 40.0})
    assert ctl[ctl.index('--params-file') + 1] == str(graph.params_file('controller_node'))
    assert _p_values(ctl) == {'kp_com_z': '40.0'}


def test_composed_document_holds_each_file_the_run_parameters_and_the_overrides():
    doc = graph.composed_params(
        [
            ('bridge_node', 'terrain.expected_step_length_m', 0.27),
            ('planner_node', 'vx_mps', 0.6),
        ]
    )
    assert set(doc) == set(graph.NODES)
    planner_file = yaml.safe_load(graph.params_file('planner_node').read_text())
    planner = doc['planner_node']['ros__parameters']
    assert planner['mass_kg'] == planner_file['/**']['ros__parameters']['mass_kg']
    assert planner['vx_mps'] == 0.6 and planner['use_sim_time'] is False
    bridge = doc['bridge_node']['ros__parameters']
    assert bridge['terrain']['expected_step_length_m'] == 0.27
    assert 'mode' in bridge  # from bridge.yaml
    controller = doc['controller_node']['ros__parameters']
    controller_file = yaml.safe_load(graph.params_file('controller_node').read_text())
    assert controller['kp_com_z'] == controller_file['/**']['ros__parameters']['kp_com_z']
    assert controller['use_sim_time'] is False and 'params_file' not in controller


def test_composed_document_refuses_a_file_without_the_node_section(tmp_path):
    bad = tmp_path / 'planner.yaml'
    bad.write_text('someone_else:\n  ros__parameters:\n    a: 1\n')
    with pytest.raises(ValueError, match='no section'):
        graph.composed_params([], {'planner_node': bad})


def test_the_step_period_is_the_planners_and_the_step_length_is_clipped():
    pp = PlannerParams()
    assert gait.step_period_s(pp) == 0.45  # t_ssp_s + t_dsp_s, to the nanosecond
    assert gait.expected_step_length(0.6, pp) == 0.6 * 0.45  # the run script's 0.27 m
    assert gait.expected_step_length(-0.6, pp) == gait.expected_step_length(0.6, pp)
    assert gait.expected_step_length(0.1, pp) == gait.MIN_STEP_LENGTH_M
    assert gait.expected_step_length(1.5, pp) == gait.MAX_STEP_LENGTH_M
    slow = PlannerParams(t_ssp_s=0.4)  # 0.5 s steps
    assert gait.step_period_s(slow) == 0.5
    assert gait.expected_step_length(0.6, slow) == pytest.approx(0.3)


@dataclass(frozen=True)
class _Params:
    gain: float = 1.0
    count: int = 2
    enabled: bool = False
    name: str = 'a'


def test_dataclass_overrides_are_typed_from_the_fields():
    got = dataclass_overrides(['gain=2.5', 'count=3', 'enabled=yes', 'name=b'], _Params)
    assert got == {'gain': 2.5, 'count': 3, 'enabled': True, 'name': 'b'}
    with pytest.raises(SystemExit, match="tool: unknown parameter 'speed=1' for _Params"):
        dataclass_overrides(['speed=1'], _Params, 'tool')
    with pytest.raises(SystemExit, match='unknown parameter'):
        dataclass_overrides(['gain'], _Params)


def test_name_value_overrides_keep_numbers_and_strings_and_report_malformed_items():
    got, errors = name_value_overrides(['vx_mps=0.6', 'mode=walk', 'broken', '=1'])
    assert got == {'vx_mps': 0.6, 'mode': 'walk'}
    assert len(errors) == 2 and "'broken'" in errors[0]
