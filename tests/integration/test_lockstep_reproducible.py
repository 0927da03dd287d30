"""Lockstep with the planner is reproducible: the same short walk twice gives the same bytes.

Claim: bridge, planner and controller (the real nodes, one process each, the graph's run
parameters: `wait_for_planner`) run the same scenario twice, strict and pipelined lockstep (a
release at 0.3 s, walking at 0.5 m/s from 1.0 s, to 2.0 s of sim time); per tick, the
`/cassie/state` payloads are identical between the two runs, and so are the planner's
references (`/planner/reference`, every one by its sequence number) and its answers
(`/planner/ack`). Every state carries the planner answer to the last low-rate tick before it,
and the robot did walk (references of several steps), so the states are not trivially equal.
The probe in this process subscribes with a deep reliable queue and matches planner and bridge
before the controller starts the loop; the bridge's writer keeps 1 + L states and the bridge
does not wait for the probe, so a probe that falls behind may miss some states: the comparison
covers the ticks both runs received, which must be nearly all of them. Every reference and
every planner answer must be seen.
"""

from __future__ import annotations

import json
from pathlib import Path

from downstep_tools import graph
import pytest

pytestmark = pytest.mark.ros

N_LOW = 10  # 2 kHz / 200 Hz
RELEASE_S, WALK_START_S, END_S, SPEED_MPS = 0.3, 1.0, 2.0, 0.5
N_TICKS = round(END_S / 0.0005)


def params(latency: int, stats: Path) -> dict:
    return {
        'bridge_node': {
            **graph.RUN_PARAMS['bridge_node'],
            'mode': 'lockstep',
            'command_latency_ticks': latency,
            'release_after_s': RELEASE_S,
            'max_sim_time_s': END_S,
            'stats_path': str(stats),
        },
        'planner_node': {
            **graph.RUN_PARAMS['planner_node'],
            'vx_mps': SPEED_MPS,
            't_walk_start_s': WALK_START_S,
        },
        'controller_node': dict(graph.RUN_PARAMS['controller_node']),
    }


class Probe:
    """Raw bytes of /cassie/state, /cassie/state/low_rate, /planner/reference, /planner/ack."""

    def __init__(self, test_node):
        from downstep_common.cdr import StateDecoder
        from downstep_msgs.msg import CassieState, PlannerAck, PlannerReference
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.serialization import deserialize_message

        self.node, self.dec, self._deser = test_node, StateDecoder(), deserialize_message
        self._ref_type, self._ack_type = PlannerReference, PlannerAck
        self.states: dict[int, bytes] = {}
        self.low: dict[int, bytes] = {}
        self.refs: dict[int, bytes] = {}  # sequence -> bytes
        self.acks: dict[int, bytes] = {}  # tick -> bytes
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        n = test_node.node
        self.bridge_subs = (
            n.create_subscription(CassieState, '/cassie/state', self.on_state, qos, raw=True),
            n.create_subscription(
                CassieState, '/cassie/state/low_rate', self.on_low, qos, raw=True
            ),
        )
        self.planner_subs = (
            n.create_subscription(
                PlannerReference, '/planner/reference', self.on_ref, qos, raw=True
            ),
            n.create_subscription(PlannerAck, '/planner/ack', self.on_ack, qos, raw=True),
        )

    def matched(self, subs) -> bool:
        return all(sub.get_publisher_count() >= 1 for sub in subs)

    def _tick(self, raw: bytes) -> int:
        return self.dec.stamp_and_tick(raw)[2]

    def on_state(self, raw: bytes) -> None:
        self.states.setdefault(self._tick(raw), bytes(raw))  # a re-published state: the first

    def on_low(self, raw: bytes) -> None:
        self.low.setdefault(self._tick(raw), bytes(raw))

    def on_ref(self, raw: bytes) -> None:
        self.refs[self._deser(raw, self._ref_type).sequence] = bytes(raw)

    def on_ack(self, raw: bytes) -> None:
        self.acks.setdefault(self._deser(raw, self._ack_type).tick, bytes(raw))


def run_once(processes, ros_node, tmp_path: Path, latency: int, run: int) -> tuple[Probe, dict]:
    stats = tmp_path / f'bridge-{latency}-{run}.json'
    p = params(latency, stats)
    probe = Probe(ros_node(f'probe_{latency}_{run}'))
    names = {name: f'{name.removesuffix("_node")}-{latency}-{run}' for name in graph.NODES}
    # The probe matches the planner, then the bridge (which re-publishes state 0 until the first
    # command), and only then does the controller start the loop: the probe sees every
    # reference and answer, and the states from the first on.
    procs = {}
    for name, subs in (
        ('planner_node', probe.planner_subs),
        ('bridge_node', probe.bridge_subs),
        ('controller_node', ()),
    ):
        procs[name] = processes.start_node(name, p[name], names[name])
        matched = probe.node.wait_for(lambda subs=subs: probe.matched(subs), timeout=120.0)
        assert matched, processes.report()
    bridge = procs['bridge_node']
    ok = probe.node.wait_for(lambda: not bridge.running, timeout=600.0)
    assert ok, f'the bridge did not reach {END_S} s of sim time:\n{processes.report()}'
    assert bridge.poll() == 0, processes.report()
    probe.node.spin_for(0.5)  # the last messages in flight
    for name in ('controller_node', 'planner_node'):
        assert processes.stop(procs[name]) == 0, processes.report()
    probe.node.close()  # it must not take the next run's messages
    return probe, json.loads(stats.read_text())


def _ref_differences(a: dict, b: dict) -> str:
    from downstep_msgs.msg import PlannerReference
    from rclpy.serialization import deserialize_message

    out = []
    for seq in sorted(set(a) | set(b)):
        if a.get(seq) == b.get(seq):
            continue
        if seq not in a or seq not in b:
            out.append(f'#{seq} in one run only')
            continue
        ma, mb = (deserialize_message(x[seq], PlannerReference) for x in (a, b))
        fields = [
            f'{name} {getattr(ma, name)} vs {getattr(mb, name)}'
            for name in ma.get_fields_and_field_types()
            if getattr(ma, name) != getattr(mb, name)
        ]
        out.append(f'#{seq} (state {ma.state_tick}): ' + '; '.join(fields))
    return '\n'.join(out[:5])


@pytest.mark.parametrize('latency', [0, 1], ids=['strict', 'pipelined'])
def test_the_same_walk_twice_gives_identical_states_and_references(
    processes, ros_node, tmp_path, latency
):
    from downstep_msgs.msg import PlannerReference
    from rclpy.serialization import deserialize_message

    (a, stats_a), (b, stats_b) = (
        run_once(processes, ros_node, tmp_path, latency, run) for run in (0, 1)
    )
    for stats in (stats_a, stats_b):
        assert stats['ticks'] == N_TICKS and stats['wait_for_planner'] is True
        assert stats['watchdog_trips'] == 0 and stats['planner_timeouts'] == 0
    print(
        f'\nlatency {latency}: states received {len(a.states)} / {len(b.states)} of '
        f'{N_TICKS + 1}; references {len(a.refs)} / {len(b.refs)}; the bridge waited for the '
        f'planner {stats_a["planner_waits"]} / {stats_b["planner_waits"]} times; RTF '
        f'{stats_a["stepping_rtf"]:.3f} / {stats_b["stepping_rtf"]:.3f}'
    )
    # the probe saw nearly every state, every low-rate one, every reference and every answer
    for probe in (a, b):
        assert len(probe.states) >= 0.95 * (N_TICKS + 1)
        assert len(probe.low) >= 0.95 * (N_TICKS // N_LOW + 1)
        assert set(probe.acks) == set(range(0, N_TICKS + 1, N_LOW))  # every low-rate state
        assert set(probe.refs) == set(range(1, len(probe.refs) + 1))  # 1..n, none lost
    common = sorted(set(a.states) & set(b.states))
    assert len(common) >= 0.9 * (N_TICKS + 1)
    differ = [k for k in common if a.states[k] != b.states[k]]
    assert not differ, f'{len(differ)} of {len(common)} states differ, first at tick {differ[0]}'
    common_low = set(a.low) & set(b.low)
    assert len(common_low) >= 0.9 * (N_TICKS // N_LOW + 1)
    assert all(a.low[k] == b.low[k] for k in common_low)
    assert a.refs == b.refs, 'the planner references differ: ' + _ref_differences(a.refs, b.refs)
    assert a.acks == b.acks
    # every state carries the answer to the last low-rate tick before it
    for k in common:
        tick, refs = a.dec.planner_gate(a.states[k])
        assert tick == ((k - 1) // N_LOW * N_LOW if k > 0 else -1), k
        assert 0 <= refs <= len(a.refs)
    # the robot walked: references of several walking steps, answering states of the walk
    walk = [deserialize_message(r, PlannerReference) for r in a.refs.values()]
    steps = {m.step_index for m in walk if m.mode == PlannerReference.MODE_WALK}
    assert len(steps) >= 2, f'walking steps referenced: {sorted(steps)}'
    assert a.dec.decode(a.states[common[-1]]).mode == 1  # running, released
