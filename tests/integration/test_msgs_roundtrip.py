"""Every downstep_msgs type round-trips through two rclpy processes with every field intact."""

from pathlib import Path

from message_values import DistinctValues, differences, fill, leaves, message_class
import pytest

NODES = Path(__file__).resolve().parent / 'nodes'
EXPECTED_TYPES = {
    'CassieState',
    'TorqueCommand',
    'DownstepEvent',
    'TerrainState',
    'PlannerReference',
    'PlannerAck',
    'ControllerStatus',
    'CommandChannel',
    'DownstepDecision',
}


def installed_types() -> list[str]:
    from ament_index_python.packages import get_package_share_directory

    share = Path(get_package_share_directory('downstep_msgs')) / 'msg'
    return sorted(p.stem for p in share.glob('*.msg'))


@pytest.mark.ros
def test_filler_sets_every_leaf_to_a_distinct_non_default_value(ros_domain):
    for name in installed_types():
        cls = message_class(f'downstep_msgs/{name}')
        filled = dict(leaves(fill(cls(), DistinctValues())))
        default = dict(leaves(cls()))
        numbers = [
            v
            for p, v in filled.items()
            if not p.endswith('__len__') and not isinstance(v, (bool, str, bytes))
        ]
        assert len(numbers) == len(set(numbers)), f'{name}: repeated values'
        for path, value in filled.items():
            fixed_size = path.endswith('__len__') and default.get(path, 0) > 0
            if path in default and not isinstance(value, bool) and not fixed_size:
                assert value != default[path], f'{name}.{path} left at its default {value!r}'


@pytest.mark.ros
def test_every_custom_message_round_trips_through_two_processes(processes, ros_node):
    types = installed_types()
    assert EXPECTED_TYPES <= set(types), f'downstep_msgs lacks {EXPECTED_TYPES - set(types)}'
    # test -> echo_a -> echo_b -> test: two other processes, each decoding and re-encoding.
    processes.start(
        ['python', NODES / 'echo_node.py', '--input', '/roundtrip', '--output', '/roundtrip_a'],
        'echo_a',
    )
    processes.start(
        [
            'python',
            NODES / 'echo_node.py',
            '--input',
            '/roundtrip_a',
            '--output',
            '/roundtrip_echo',
        ],
        'echo_b',
    )
    node = ros_node('roundtrip_test')
    sent, received, publishers = {}, {}, {}
    for i, name in enumerate(types):
        cls = message_class(f'downstep_msgs/{name}')
        sent[name] = fill(cls(), DistinctValues(start=1000 * (i + 1)))
        publishers[name] = node.node.create_publisher(cls, f'/roundtrip/{name}', 10)
        node.node.create_subscription(
            cls, f'/roundtrip_echo/{name}', lambda msg, n=name: received.setdefault(n, msg), 10
        )

    def all_back() -> bool:
        for name in types:
            if name not in received:
                publishers[name].publish(sent[name])  # again until the chain is discovered
        return len(received) == len(types)

    assert node.wait_for(all_back, timeout=30.0), (
        f'no echo within 30 s for {sorted(set(types) - set(received))}'
    )
    problems = {name: differences(sent[name], received[name]) for name in types}
    problems = {name: p for name, p in problems.items() if p}
    assert not problems, problems
    for name in types:
        assert sent[name] == received[name]  # the generated __eq__ agrees
    for proc in processes.processes:
        assert proc.running, f'{proc.name} exited early:\n{proc.tail()}'
