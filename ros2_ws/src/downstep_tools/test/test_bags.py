"""Unit tests of the bag tools' pure parts: schema text, type hashes, CDR stamps, QoS rules,
the log clock, writer, pacing."""

import io
import json
import math
import os
from pathlib import Path
import struct

from downstep_tools.bags.bag_writer import BagWriter, counts_path, resolve_compression
from downstep_tools.bags.cdr import leading_stamp_ns
from downstep_tools.bags.downstep_request import (
    MAX_HEIGHT_M,
    DownstepRequest,
    DownstepRequestError,
)
from downstep_tools.bags.graph_topics import GRAPH_TOPICS, TopicQos, adapt_qos
from downstep_tools.bags.log_clock import LogClock
from downstep_tools.bags.recorder import TopicSelection, compatible, subscription_qos
from downstep_tools.bags.replay import Pacer, bag_channels, iter_bag_messages
from downstep_tools.bags.schema import (
    SEPARATOR,
    MessageDefinitionSource,
    SchemaError,
    TypeName,
    parse_msg_dependencies,
    split_definition,
)
from downstep_tools.paths import REPO_ROOT
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer
import numpy as np
import pytest

REPO = REPO_ROOT
VENV_SHARE = REPO / '.venv' / 'share'
# Our messages as colcon installs them: with the type descriptions (.json) the build generates
INSTALL_SHARE = REPO / 'ros2_ws' / 'install' / 'downstep_msgs' / 'share'


def repo_share(package: str) -> str:
    """Share dirs without the ament index: our messages from the source tree, the rest from
    the venv's ROS wheels."""
    if package == 'downstep_msgs':
        return str(REPO / 'ros2_ws' / 'src' / 'downstep_msgs')
    return str(VENV_SHARE / package)


def fake_share(tmp_path: Path, files: dict[str, str]):
    for name, text in files.items():
        package, _, type_name = name.partition('/')
        path = tmp_path / package / 'msg' / f'{type_name}.msg'
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return lambda package: str(tmp_path / package)


# --- schema --------------------------------------------------------------------------------


def test_dependencies_are_the_non_primitive_field_types_qualified_by_package():
    text = (
        '# comment mentioning other_pkg/Nope\n'
        'std_msgs/Header header  # trailing comment\n'
        'uint8 MODE_A = 3\n'
        'Local local\n'
        'geometry_msgs/Point[] points\n'
        'geometry_msgs/Point[3] three\n'
        'pkg_b/Thing[<=4] bounded\n'
        'float64[10] torque\n'
        '   string name\n'
        '\n'
        '    # indented comment\n'
        'bool flag\n'
    )
    assert parse_msg_dependencies(text, 'mine') == {
        'std_msgs/Header',
        'mine/Local',
        'geometry_msgs/Point',
        'pkg_b/Thing',
    }


def test_full_text_is_depth_first_sorted_each_dependency_once(tmp_path):
    share = fake_share(
        tmp_path,
        {
            'a/Root': 'b/Y y\nb/X x\nb/X x_again\n',
            'b/X': 'c/Z z\nint32 i\n',
            'b/Y': 'c/Z z\n',
            'c/Z': 'float64 v\n',
        },
    )
    text = MessageDefinitionSource(share).full_text('a/msg/Root')
    sep = f'\n{SEPARATOR}\nMSG: '
    assert text == (
        'b/Y y\nb/X x\nb/X x_again\n'
        f'{sep}b/X\nc/Z z\nint32 i\n'
        f'{sep}c/Z\nfloat64 v\n'
        f'{sep}b/Y\nc/Z z\n'
    )
    assert len(SEPARATOR) == 80 and set(SEPARATOR) == {'='}
    parts = split_definition(text)
    assert list(parts) == ['', 'b/X', 'c/Z', 'b/Y']
    assert parts[''] == 'b/Y y\nb/X x\nb/X x_again\n'


def test_full_text_errors_say_what_is_missing(tmp_path):
    share = fake_share(tmp_path, {'a/Root': 'b/Missing m\n'})
    with pytest.raises(SchemaError, match='b/Missing'):
        MessageDefinitionSource(share).full_text('a/Root')
    with pytest.raises(SchemaError, match='not understood'):
        TypeName.parse('just_a_name')
    with pytest.raises(SchemaError, match='not understood'):
        TypeName.parse('a/b/c/d')

    def no_package(package):
        raise KeyError(package)

    with pytest.raises(SchemaError, match='not found in the ament index'):
        MessageDefinitionSource(no_package).full_text('a/Root')


def test_type_names_with_and_without_namespace():
    assert TypeName.parse('std_msgs/Header').full == 'std_msgs/msg/Header'
    assert TypeName.parse('std_msgs/msg/Header') == TypeName('std_msgs', 'msg', 'Header')


def mcap_round_trip(type_name: str, text: str, msg: dict):
    """(decoded message, CDR bytes) of `msg` written to an in-memory MCAP by mcap_ros2's writer
    with the schema text alone and read back by its decoder, as a third-party reader does."""
    buf = io.BytesIO()
    writer = Ros2Writer(buf)
    schema = writer.register_msgdef(type_name, text)
    writer.write_message('/t', schema, msg, log_time=0, publish_time=0)
    writer.finish()
    buf.seek(0)
    reader = make_reader(buf, decoder_factories=[DecoderFactory()])
    ((_, _, message, decoded),) = list(reader.iter_decoded_messages())
    return decoded, message.data


@pytest.mark.parametrize(
    'name', sorted(p.stem for p in (REPO / 'ros2_ws/src/downstep_msgs/msg').glob('*.msg'))
)
def test_our_schemas_parse_and_round_trip_in_mcap_ros2(name):
    """The schema text alone (as a third-party reader gets it) encodes and decodes a message
    with every field, nested types included."""
    source = MessageDefinitionSource(repo_share)
    type_name = f'downstep_msgs/msg/{name}'
    text = source.full_text(type_name)
    assert text.startswith(source.msg_text(type_name))
    decoded, _ = mcap_round_trip(type_name, text, {})  # every field at its default
    field_names = [
        line.split()[1]
        for line in source.msg_text(type_name).splitlines()
        if line.strip() and not line.lstrip().startswith('#') and '=' not in line.split('#')[0]
    ]
    for field_name in field_names:
        assert hasattr(decoded, field_name), f'{name}.{field_name} missing after decoding'


def test_cassie_state_schema_round_trips_values():
    type_name = 'downstep_msgs/msg/CassieState'
    text = MessageDefinitionSource(repo_share).full_text(type_name)
    assert {
        'std_msgs/Header',
        'builtin_interfaces/Time',
        'geometry_msgs/Pose',
        'geometry_msgs/Point',
        'geometry_msgs/Quaternion',
        'geometry_msgs/Twist',
        'geometry_msgs/Vector3',
        'geometry_msgs/Wrench',
    } <= set(split_definition(text))
    msg = {
        'header': {'stamp': {'sec': 3, 'nanosec': 500}, 'frame_id': 'world'},
        'tick': 7,
        'qpos': [0.5, -1.25],
        'qvel': [2.0],
        'applied_torque': [float(i) for i in range(10)],
        'left_contact': True,
        'mode': 2,
        'pelvis_pose': {
            'position': {'x': 1.0, 'y': 2.0, 'z': 3.0},
            'orientation': {'w': 1.0, 'x': 0.0, 'y': 0.0, 'z': 0.0},
        },
    }
    decoded, data = mcap_round_trip(type_name, text, msg)
    assert decoded.header.stamp.sec == 3 and decoded.header.frame_id == 'world'
    assert decoded.tick == 7 and list(decoded.qpos) == [0.5, -1.25]
    assert list(decoded.applied_torque) == [float(i) for i in range(10)]
    assert decoded.pelvis_pose.position.z == 3.0 and decoded.mode == 2
    assert leading_stamp_ns(data) == 3 * 10**9 + 500  # and the cheap stamp read agrees


# --- type hash ----------------------------------------------------------------------------


def installed_share(package: str) -> str:
    if package == 'downstep_msgs':
        return str(INSTALL_SHARE / package)
    return str(VENV_SHARE / package)


def test_type_hash_is_read_from_the_installed_type_description():
    source = MessageDefinitionSource(installed_share)
    # REP 2011's hash of std_msgs/msg/Header (Jazzy)
    assert source.type_hash('std_msgs/Header') == (
        'RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01'
    )
    assert source.type_hash('rosgraph_msgs/msg/Clock').startswith('RIHS01_')


@pytest.mark.parametrize(
    'name', sorted(p.stem for p in (REPO / 'ros2_ws/src/downstep_msgs/msg').glob('*.msg'))
)
def test_type_hash_equals_the_hash_of_the_schema_text_computed_by_rosbags(name):
    """Two independent sources agree: the hash rosidl installed for the type, and the RIHS01
    that rosbags computes from the schema text a bag carries (what any reader can check)."""
    from rosbags.typesys import get_types_from_msg, get_typestore
    from rosbags.typesys.stores import Stores

    source = MessageDefinitionSource(installed_share)
    type_name = f'downstep_msgs/msg/{name}'
    types = {}
    for dependency, text in split_definition(source.full_text(type_name)).items():
        types.update(get_types_from_msg(text, dependency or type_name))
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    assert store.hash_rihs01(type_name) == source.type_hash(type_name)


def test_type_hash_errors_say_what_is_wrong(tmp_path):
    share = fake_share(tmp_path, {'a/Root': 'int32 i\n'})
    with pytest.raises(SchemaError, match='no type description'):
        MessageDefinitionSource(share).type_hash('a/Root')
    for content, needle in (
        ('not json', 'no type hash'),
        ('{"type_hashes": [{"type_name": "a/msg/Other", "hash_string": "x"}]}', 'no type hash'),
        ('{"type_hashes": [{"type_name": "a/msg/Root", "hash_string": "RIHS01_ab"}]}', 'RIHS01'),
    ):
        (tmp_path / 'a' / 'msg' / 'Root.json').write_text(content)
        with pytest.raises(SchemaError, match=needle):
            MessageDefinitionSource(share).type_hash('a/Root')
    good = 'RIHS01_' + '0123456789abcdef' * 4
    (tmp_path / 'a' / 'msg' / 'Root.json').write_text(
        json.dumps({'type_hashes': [{'type_name': 'a/msg/Root', 'hash_string': good}]})
    )
    assert MessageDefinitionSource(share).type_hash('a/msg/Root') == good


def test_writer_records_the_type_hash_as_rosbag2_does(tmp_path):
    bag = tmp_path / 'h.mcap'
    writer = BagWriter(bag, definitions=MessageDefinitionSource(installed_share))
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock', TopicQos(depth=1))
    writer.add_topic('/given', 'std_msgs/msg/Header', type_hash='RIHS01_' + 'ab' * 32)
    writer.close()
    no_json = BagWriter(tmp_path / 'n.mcap', definitions=MessageDefinitionSource(repo_share))
    no_json.add_topic('/state', 'downstep_msgs/msg/CassieState')  # the source tree: no .json
    assert no_json.type_hash('/state') == ''
    no_json.close()
    with open(bag, 'rb') as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    clock_hash = MessageDefinitionSource(installed_share).type_hash('rosgraph_msgs/msg/Clock')
    assert channels['/clock'].metadata['topic_type_hash'] == clock_hash
    assert 'offered_qos_profiles' in channels['/clock'].metadata
    assert channels['/given'].metadata['topic_type_hash'] == 'RIHS01_' + 'ab' * 32


# --- log clock -----------------------------------------------------------------------------


class Sink:
    """What a LogClock writes: (channel, data, log time, publish time, sequence)."""

    def __init__(self):
        self.rows = []

    def __call__(self, channel_id, data, log_ns, publish_ns, sequence):
        self.rows.append((channel_id, data, log_ns, publish_ns, sequence))

    def log_times(self):
        return [r[2] for r in self.rows]


def test_log_time_is_the_latest_clock_and_never_goes_back():
    sink = Sink()
    clock = LogClock(sink)
    wall = 1_700_000_000_000_000_000
    clock.clock(1_000)
    clock.message(1, b'a', wall + 1, wall + 1, 0)
    clock.message(2, b'b', wall + 2, wall + 2, 0)  # any stamp: placed at the clock
    clock.clock(1_500)
    clock.message(1, b'c', wall + 3, wall + 3, 1)
    clock.clock(1_200)  # a /clock that goes back does not move the log time back
    clock.message(1, b'd', wall + 4, wall + 4, 2)
    clock.clock(2_000)
    clock.message(1, b'e', wall + 5, wall + 5, 3)
    assert sink.log_times() == [1_000, 1_000, 1_500, 1_500, 2_000]
    assert [r[3] for r in sink.rows] == [wall + k for k in range(1, 6)]  # receive time kept
    facts = clock.facts()
    assert facts['log_time'] == 'sim_clock' and facts['clock_regressions'] == 1
    assert facts['clock_messages'] == 4 and facts['first_clock_ns'] == 1_000
    assert (facts['receive_start_time_ns'], facts['receive_end_time_ns']) == (wall + 1, wall + 5)


def test_messages_before_the_first_clock_are_written_at_its_time_in_receipt_order():
    sink = Sink()
    clock = LogClock(sink)
    for k in range(3):
        clock.message(k, bytes([k]), 100 + k, 100 + k, k)
    assert sink.rows == []  # held
    clock.clock(5_000)
    clock.message(9, b'x', 200, 200, 0)
    assert [r[0] for r in sink.rows] == [0, 1, 2, 9]
    assert sink.log_times() == [5_000] * 4
    clock.finish()
    assert len(sink.rows) == 4 and clock.facts()['held_before_first_clock'] == 3


def test_without_any_clock_the_bag_falls_back_to_the_receive_time():
    sink = Sink()
    clock = LogClock(sink)
    clock.message(1, b'a', 100, 7, None)
    clock.message(1, b'b', 105, 8, None)
    clock.finish()
    assert sink.log_times() == [100, 105] and [r[3] for r in sink.rows] == [7, 8]
    assert clock.facts()['log_time'] == 'receive'
    assert clock.facts()['log_time_fallback'] == 'no /clock received'
    limited = LogClock(sink := Sink(), pending_limit=2)
    for k in range(4):
        limited.message(1, b'', 10 + k, 0, None)
    limited.clock(99)  # too late: the bag is on the receive time for good
    limited.message(1, b'', 20, 0, None)
    assert sink.log_times() == [10, 11, 12, 13, 20]
    assert 'more than 2 messages' in limited.facts()['log_time_fallback']


def test_receive_mode_and_bad_arguments():
    sink = Sink()
    clock = LogClock(sink, 'receive')
    clock.clock(5)
    clock.message(1, b'a', 100, 100, None)
    assert sink.log_times() == [100] and clock.facts()['log_time'] == 'receive'
    assert clock.facts()['log_time_fallback'] is None
    with pytest.raises(ValueError, match='accepted: clock, receive'):
        LogClock(sink, 'header')
    with pytest.raises(ValueError, match='pending_limit'):
        LogClock(sink, pending_limit=-1)


def test_a_bag_on_the_sim_clock_opens_in_rosbags_with_the_clock_span(tmp_path):
    """Written through the LogClock as the recorder does, read by rosbags' AnyReader: every
    message, and the timeline [start, end) = the span of /clock, not of the wall clock."""
    from rosbags.highlevel import AnyReader

    bag = tmp_path / 's.mcap'
    writer = BagWriter(bag, definitions=MessageDefinitionSource(installed_share))
    clock_id = writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock', TopicQos(depth=1))
    header_id = writer.add_topic('/h', 'std_msgs/msg/Header')
    log_clock = LogClock(writer.write)
    wall0 = 1_700_000_000_000_000_000
    header = b'\x00\x01\x00\x00' + struct.pack('<iI', 7, 0) + struct.pack('<I', 1) + b'\x00'
    log_clock.message(header_id, header, wall0, wall0, 0)  # before the first /clock
    for k in range(1, 101):  # 0.5 ms of sim time per tick, received 4 ms of wall time apart
        t_sim = 2_000_000_000 + k * 500_000
        clock_cdr = b'\x00\x01\x00\x00' + struct.pack('<iI', *divmod(t_sim, 10**9))
        log_clock.clock(t_sim)
        log_clock.message(clock_id, clock_cdr, wall0 + 4_000_000 * k, wall0 + 4_000_000 * k, k)
        log_clock.message(header_id, header, wall0 + 4_000_000 * k + 1, 0, k)
    log_clock.finish()
    writer.close(**log_clock.facts())
    with AnyReader([bag]) as reader:
        assert reader.start_time == 2_000_500_000
        assert reader.end_time - 1 == 2_050_000_000  # rosbags' end is exclusive
        messages = list(reader.messages())
        assert len(messages) == 201 == reader.message_count
        times = [t for _, t, _ in messages]
        assert times == sorted(times)
        last = reader.deserialize(messages[-2][2], 'rosgraph_msgs/msg/Clock')
        assert last.clock.sec * 10**9 + last.clock.nanosec == 2_050_000_000
    saved = json.loads(counts_path(bag).read_text())
    assert saved['log_time'] == 'sim_clock' and saved['held_before_first_clock'] == 1
    assert saved['duration_s'] == pytest.approx(0.0495)


def sim_run_bag(path: Path) -> dict:
    """A bag as the recorder writes one of a run at a real-time factor of 1/4: /clock at 2 kHz,
    and /cassie/state/low_rate at 200 Hz, through the LogClock (two states
    arrive before the first /clock; the clock is stuck for a while, so several states share a
    log time). Returns the sim times [ns] of the states and of the clock."""
    from mcap_ros2._dynamic import serialize_dynamic

    source = MessageDefinitionSource(installed_share)
    writer = BagWriter(path, definitions=source)
    log_clock = LogClock(writer.write)

    def encoder(type_name):
        return serialize_dynamic(type_name, source.full_text(type_name))[type_name]

    encode_clock = encoder('rosgraph_msgs/msg/Clock')
    encode_state = encoder('downstep_msgs/msg/CassieState')
    ids = {
        topic: writer.add_topic(topic, GRAPH_TOPICS[topic].type_name, GRAPH_TOPICS[topic].qos)
        for topic in ('/clock', '/cassie/state/low_rate')
    }
    wall = 1_700_000_000_000_000_000

    def stamp(t_ns):
        return {'sec': t_ns // 10**9, 'nanosec': t_ns % 10**9}

    def state(t_ns, k):
        data = encode_state({'header': {'stamp': stamp(t_ns)}, 'tick': k})
        log_clock.message(ids['/cassie/state/low_rate'], data, wall, wall, k)

    state(0, 0)  # the discovery re-publication, before the first /clock
    state(0, 0)
    clock_ns, state_ns = [], [0, 0]
    for k in range(1, 2001):  # 1 s of sim time
        t_ns = k * 500_000
        wall += 2_000_000  # 4 times slower than real time
        if not 800 < k < 900:  # /clock stuck: its reader is late
            clock_ns.append(t_ns)
            log_clock.clock(t_ns)
            log_clock.message(ids['/clock'], encode_clock({'clock': stamp(t_ns)}), wall, wall, k)
        if k % 10 == 0:
            state(t_ns, k)
            state_ns.append(t_ns)
    log_clock.finish()
    writer.close(**log_clock.facts())
    return {'state_ns': state_ns, 'clock_ns': clock_ns}


def test_series_time_axis_is_the_header_stamps_on_a_sim_clock_bag(tmp_path):
    from downstep_tools import series

    bag = tmp_path / 'run.mcap'
    truth = sim_run_bag(bag)
    s = series.load(bag)
    assert np.array_equal(s.t, np.array(truth['state_ns']) * 1e-9)
    with open(bag, 'rb') as f:
        logs = [m.log_time for _, _, m in make_reader(f).iter_messages(['/cassie/state/low_rate'])]
    assert logs[:2] == [truth['clock_ns'][0]] * 2 and logs == sorted(logs)
    assert len(set(logs[80:91])) < len(logs[80:91])  # states sharing a log time keep order


def test_trim_keeps_the_sim_timeline_and_the_channel_metadata(tmp_path):
    from downstep_tools import trim
    from rosbags.highlevel import AnyReader

    bag, out = tmp_path / 'run.mcap', tmp_path / 'trimmed.mcap'
    truth = sim_run_bag(bag)
    assert trim.main([str(bag), str(out), '--exclude', '^/clock$']) == 0
    with open(bag, 'rb') as f, open(out, 'rb') as g:
        before, after = make_reader(f), make_reader(g)
        old = {c.topic: c.metadata for c in before.get_summary().channels.values()}
        new = {c.topic: c.metadata for c in after.get_summary().channels.values()}
        kept = [(c.topic, m) for _, c, m in before.iter_messages() if c.topic != '/clock']
        got = [(c.topic, m) for _, c, m in after.iter_messages()]
    assert set(new) == {'/cassie/state/low_rate'}
    for topic, metadata in new.items():
        assert metadata == old[topic] and metadata['topic_type_hash'].startswith('RIHS01_')
    assert [(t, m.log_time, m.publish_time, m.data) for t, m in got] == [
        (t, m.log_time, m.publish_time, m.data) for t, m in kept
    ]
    with AnyReader([out]) as reader:
        assert reader.start_time == truth['clock_ns'][0]
        assert reader.end_time - 1 == truth['state_ns'][-1]
        assert reader.message_count == len(truth['state_ns'])
    for argv in (
        [str(bag), str(out)],  # the output exists
        [str(tmp_path / 'none.mcap'), str(tmp_path / 'x.mcap')],
        [str(bag), str(tmp_path / 'y.mcap'), '--exclude', '('],
    ):
        with pytest.raises(SystemExit) as exit_info:
            trim.main(argv)
        assert exit_info.value.code == 2


# --- CDR stamp -----------------------------------------------------------------------------


def test_leading_stamp_in_both_byte_orders_and_short_or_unknown_payloads():
    assert leading_stamp_ns(b'\x00\x01\x00\x00' + struct.pack('<iI', 12, 34)) == 12 * 10**9 + 34
    assert leading_stamp_ns(b'\x00\x00\x00\x00' + struct.pack('>iI', -1, 5)) == -(10**9) + 5
    assert leading_stamp_ns(b'\x00\x01\x00\x00' + b'\x00' * 7) is None
    assert leading_stamp_ns(b'\x07\x07\x00\x00' + b'\x00' * 8) is None


# --- QoS -----------------------------------------------------------------------------------


def test_qos_adaptation_follows_the_request_offered_rules():
    reliable, best_effort = TopicQos(True), TopicQos(False)
    latched = TopicQos(True, transient_local=True, depth=5)
    assert adapt_qos([reliable, reliable]).reliable
    assert not adapt_qos([reliable, best_effort]).reliable
    assert adapt_qos([latched]).transient_local
    assert not adapt_qos([latched, reliable]).transient_local
    assert adapt_qos([latched, TopicQos(depth=30)]).depth == 30
    for offered in ([reliable, best_effort], [latched, reliable], [latched], [best_effort]):
        adapted = adapt_qos(offered)
        assert all(compatible(adapted, q) for q in offered)
    assert not compatible(reliable, best_effort)
    assert not compatible(latched, reliable)
    assert compatible(best_effort, latched)
    with pytest.raises(ValueError):
        adapt_qos([])
    with pytest.raises(ValueError, match='depth'):
        TopicQos(depth=0)


def test_subscription_qos_uses_publishers_then_the_graph_then_waits():
    status = subscription_qos('/controller/status', [], depth=2000)
    assert not status.reliable and status.depth == 2000  # best effort per the graph
    assert subscription_qos('/downstep/announce', [], 5).transient_local
    assert subscription_qos('/unknown', [], 100) is None
    found = subscription_qos('/unknown', [TopicQos(False, depth=50)], 10)
    assert found == TopicQos(False, False, 50)


def test_qos_metadata_round_trips_and_reads_rosbag2_spellings():
    for qos in (TopicQos(), TopicQos(False, True, 7)):
        assert TopicQos.from_metadata(qos.to_metadata()) == qos
    text = (
        '- history: keep_last\n  depth: 3\n  reliability: best_effort\n'
        '  durability: transient_local\n'
    )
    assert TopicQos.from_metadata(text) == TopicQos(False, True, 3)
    assert TopicQos.from_metadata('') is None
    assert TopicQos.from_metadata(': not yaml [') is None


def test_graph_table_matches_the_graph_document():
    assert not GRAPH_TOPICS['/controller/status'].qos.reliable
    assert GRAPH_TOPICS['/downstep/announce'].qos.transient_local
    assert GRAPH_TOPICS['/cassie/state'].qos.depth == 1
    assert all(
        spec.name == topic and spec.type_name.count('/') == 2
        for topic, spec in GRAPH_TOPICS.items()
    )


def test_topic_selection():
    with pytest.raises(ValueError, match='nothing to record'):
        TopicSelection()
    with pytest.raises(ValueError, match='absolute'):
        TopicSelection(('clock',))
    with pytest.raises(ValueError, match='regular expression'):
        TopicSelection(record_all=True, exclude='(')
    everything = TopicSelection(record_all=True, exclude='^/cassie/odom$')
    assert everything.wants('/anything') and not everything.wants('/rosout')
    assert not everything.wants('/cassie/odom')
    assert '/cassie/odom' not in everything.known_up_front()
    assert set(everything.known_up_front()) == set(GRAPH_TOPICS) - {'/cassie/odom'}
    some = TopicSelection(('/clock', '/custom'))
    assert some.wants('/custom') and not some.wants('/cassie/state')
    assert some.known_up_front() == ['/clock']


# --- writer and replay plan ------------------------------------------------------------------


def test_writer_counts_gaps_schemas_and_counts_json(tmp_path):
    bag = tmp_path / 'w.mcap'
    writer = BagWriter(
        bag, compression='lz4', chunk_size=4096, definitions=MessageDefinitionSource(repo_share)
    )
    clock = writer.add_topic('/clock', 'rosgraph_msgs/Clock', TopicQos(depth=1))
    assert writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock') == clock
    with pytest.raises(ValueError, match='already recorded'):
        writer.add_topic('/clock', 'std_msgs/msg/Header')
    status = writer.add_topic(
        '/controller/status', 'downstep_msgs/msg/ControllerStatus', TopicQos(reliable=False)
    )
    for i, seq in enumerate([1, 2, 3, 6, 7]):  # 4 and 5 lost
        data = b'\x00\x01\x00\x00' + struct.pack('<iI', i, 0) + bytes(200)
        writer.write(clock, data, 1_000 + i, i * 10**9, sequence=seq)
    writer.write(status, b'\x00\x01\x00\x00' + bytes(8), 999, sequence=5)  # 1 to 4 lost
    assert writer.sequence_gaps() == {'/clock': 2, '/controller/status': 4}
    for seq in (1, 2):  # a second publisher: its numbers interleave with the first one's
        writer.write(status, b'\x00\x01\x00\x00' + bytes(8), 1_000 + seq, sequence=seq)
    summary = writer.close(note='x')
    assert summary.counts == {'/clock': 5, '/controller/status': 3}
    assert summary.sequence_gaps == {'/clock': 2, '/controller/status': None}
    saved = json.loads(counts_path(bag).read_text())
    assert saved['counts'] == summary.counts and saved['total'] == 8 and saved['note'] == 'x'
    assert saved['start_time_ns'] == 999 and saved['end_time_ns'] == 1_004
    with open(bag, 'rb') as f:
        reader = make_reader(f)
        s = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        assert {c.compression for c in s.chunk_indexes} == {'lz4'} and len(s.chunk_indexes) >= 2
        assert {x.name: x.encoding for x in s.schemas.values()} == {
            'rosgraph_msgs/msg/Clock': 'ros2msg',
            'downstep_msgs/msg/ControllerStatus': 'ros2msg',
        }
        messages = list(reader.iter_messages(topics=['/clock']))
        assert [m.sequence for _, _, m in messages] == [1, 2, 3, 6, 7]
        assert [m.publish_time for _, _, m in messages] == [i * 10**9 for i in range(5)]
    channels = {c.topic: c for c in bag_channels(bag)}
    assert channels['/controller/status'].qos == TopicQos(reliable=False)
    assert channels['/clock'].qos == TopicQos(depth=1) and channels['/clock'].count == 5
    assert [t for t, _, _ in iter_bag_messages(bag)][:2] == ['/controller/status', '/clock']


def test_writer_validates_arguments(tmp_path):
    with pytest.raises(ValueError, match='compression'):
        resolve_compression('gzip')
    with pytest.raises(ValueError, match='chunk_size'):
        BagWriter(tmp_path / 'x.mcap', chunk_size=10)


def test_pacer_maps_log_time_linearly_by_rate():
    pacer = Pacer(t_log_start_ns=5 * 10**9, t_wall_start_s=100.0, rate=2.0)
    assert pacer.wall_time_s(5 * 10**9) == 100.0
    assert pacer.wall_time_s(7 * 10**9) == pytest.approx(101.0)
    fast = Pacer(0, 3.0, rate=math.inf)
    assert fast.wall_time_s(10**12) == 3.0
    for rate in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match='rate'):
            Pacer(0, 0.0, rate)


# --- downstep request ------------------------------------------------------------------------


@pytest.mark.parametrize(
    'kind, height, length, x_start, accepted',
    [
        ('planned', 0.1, None, None, True),
        ('unplanned', MAX_HEIGHT_M, math.inf, -2.0, True),
        ('planned', 1e-3, 0.4, 3.0, True),
        ('planned', MAX_HEIGHT_M + 1e-9, None, None, False),
        ('planned', 0.0, None, None, False),
        ('planned', -0.1, None, None, False),
        ('planned', math.nan, None, None, False),
        ('planned', math.inf, None, None, False),
        ('curb', 0.1, None, None, False),
        ('planned', 0.1, 0.0, None, False),
        ('planned', 0.1, math.nan, None, False),
        ('planned', 0.1, None, math.inf, False),
    ],
)
def test_downstep_request_bounds(kind, height, length, x_start, accepted):
    if accepted:
        request = DownstepRequest(kind, height, length, x_start)
        assert kind in request.describe()
    else:
        with pytest.raises(DownstepRequestError, match='accepted'):
            DownstepRequest(kind, height, length, x_start)


# --- command lines ---------------------------------------------------------------------------


def test_recorder_and_replayer_argument_errors_exit_2(tmp_path, capsys):
    from downstep_tools.bags import recorder_node, replay_node

    for argv in (
        [],
        ['--all', '--queue-depth', '0'],
        ['--all', '--batch-delay', '1'],
        ['--all', '--discovery-period', '0'],
    ):
        with pytest.raises(SystemExit) as exit_info:
            recorder_node.parse_args([*argv, '-o', str(tmp_path / 'r.mcap')])
        assert exit_info.value.code == 2
    args = recorder_node.parse_args(['/a', '/b', '-o', str(tmp_path / 'r.mcap')])
    assert args.selection.topics == ('/a', '/b')
    bag = tmp_path / 'b.mcap'
    writer = BagWriter(bag, definitions=MessageDefinitionSource(repo_share))
    writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    writer.close()
    for argv in (
        [str(bag), '--rate', '-1'],
        [str(bag), '--topics', '/x'],
        [str(tmp_path / 'none.mcap')],
        [str(bag), '--queue-depth', '0'],
    ):
        with pytest.raises(SystemExit) as exit_info:
            replay_node.parse_args(argv)
        assert exit_info.value.code == 2
    assert [c.topic for c in replay_node.parse_args([str(bag)]).channels] == ['/clock']
    capsys.readouterr()


def test_fastdds_profile_is_valid_xml_with_a_deep_shm_queue(tmp_path, monkeypatch):
    import xml.etree.ElementTree as ET

    from downstep_tools.bags.recorder import fastdds_profile_xml
    from downstep_tools.bags.recorder_node import configure_fastdds

    ns = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'
    for localhost in (True, False):
        root = ET.fromstring(fastdds_profile_xml(4096, localhost))
        kinds = [t.find(f'{ns}type').text for t in root.iter(f'{ns}transport_descriptor')]
        assert kinds == (['SHM'] if localhost else ['SHM', 'UDPv4'])
        assert root.find(f'.//{ns}port_queue_capacity').text == '4096'
        refs = [r.text for r in root.iter(f'{ns}transport_id')]
        assert len(refs) == 2 * len(kinds)  # every descriptor is used by the participant
    with pytest.raises(ValueError):
        fastdds_profile_xml(0, True)
    for variable in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE'):
        monkeypatch.setenv(variable, 'x')  # so that monkeypatch restores the original state:
        monkeypatch.delenv(variable)  # configure_fastdds sets os.environ itself
    monkeypatch.setenv('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    path = configure_fastdds(100, tmp_path, log=lambda _: None)
    assert path.exists() and str(path) == os.environ['FASTRTPS_DEFAULT_PROFILES_FILE']
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', '/mine.xml')
    monkeypatch.delenv('FASTRTPS_DEFAULT_PROFILES_FILE')
    assert configure_fastdds(100, tmp_path, log=lambda _: None) is None  # the user's wins
    monkeypatch.setenv('RMW_IMPLEMENTATION', 'rmw_cyclonedds_cpp')
    assert configure_fastdds(100, tmp_path, log=lambda _: None) is None


def test_no_fastdds_profile_leaks_into_later_tests():
    # The test above must not leave its profile variable to the ROS tests that follow
    # (their recorder would then keep Fast DDS's shallow SHM queue).
    assert '.recorder_fastdds_' not in os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
