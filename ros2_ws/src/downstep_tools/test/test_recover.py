"""Bags that survive their recorder: chunks bounded by log time, recovery of a bag without its
summary, one-line errors for truncated, empty or foreign files, honest sequence gaps (no ROS)."""

import json
from pathlib import Path
import shutil
import struct
import subprocess
import sys

from downstep_tools import summary as run_summary
from downstep_tools.bags.bag_writer import CHUNK_SPAN_NS, BagWriter, counts_path
from downstep_tools.bags.graph_topics import TopicQos
from downstep_tools.bags.recover import (
    BagError,
    NothingToRecoverError,
    bag_problem,
    check_bag,
    recover_bag,
)
from downstep_tools.bags.schema import MessageDefinitionSource
from downstep_tools.paths import REPO_ROOT
from mcap.reader import make_reader
import pytest

TICK_NS = 500_000  # 2 kHz [ns]
SCRIPTS = REPO_ROOT / 'scripts'


def repo_share(package: str) -> str:
    if package == 'downstep_msgs':
        return str(REPO_ROOT / 'ros2_ws' / 'src' / 'downstep_msgs')
    return str(REPO_ROOT / '.venv' / 'share' / package)


def clock_bytes(t_ns: int) -> bytes:
    """A rosgraph_msgs/Clock in CDR (little endian)."""
    return b'\x00\x01\x00\x00' + struct.pack('<iI', t_ns // 10**9, t_ns % 10**9)


def open_writer(path: Path, **kw) -> tuple[BagWriter, int, int]:
    writer = BagWriter(path, definitions=MessageDefinitionSource(repo_share), **kw)
    clock = writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock', TopicQos(depth=1))
    state = writer.add_topic('/padding', 'std_msgs/msg/String', TopicQos())
    return writer, clock, state


def write_ticks(writer, clock, pad, first: int, n: int) -> None:
    """Ticks first..first+n-1: /clock at its own time, and 1 kB beside it (a state's size)."""
    for k in range(first, first + n):
        t = k * TICK_NS
        writer.write(clock, clock_bytes(t), t, t, sequence=k + 1)
        writer.write(pad, struct.pack('<I', 1000) + bytes(1000), t, t, sequence=k + 1)


def snapshot(path: Path, to: Path) -> Path:
    """The bag file as a SIGKILL would leave it now (what the OS has of it)."""
    shutil.copyfile(path, to)
    return to


def last_clock_ns(bag: Path) -> int:
    with open(bag, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        return max(m.log_time for _, _, m in reader.iter_messages(topics=['/clock']))


def test_a_killed_writer_loses_at_most_one_chunk_span_of_log_time(tmp_path):
    """At any moment the file holds every message older than CHUNK_SPAN_NS of log time (on
    main, 4 MiB chunks through a 1 MiB file buffer: nothing for the first seconds)."""
    bag = tmp_path / 'live.mcap'
    writer, clock, pad = open_writer(bag)
    written = 0
    for i, n in enumerate((1, 700, 1300, 1, 2999, 4000)):
        write_ticks(writer, clock, pad, written, n)
        written += n
        now_ns = (written - 1) * TICK_NS
        copy = snapshot(bag, tmp_path / f'killed{i}.mcap')
        assert 'truncated' in bag_problem(copy)
        if now_ns < CHUNK_SPAN_NS:
            with pytest.raises(NothingToRecoverError, match='before writing its first chunk'):
                recover_bag(copy, tmp_path / f'r{i}.mcap')
            continue
        recovery = recover_bag(copy, tmp_path / f'r{i}.mcap')
        lost_ns = now_ns - last_clock_ns(tmp_path / f'r{i}.mcap')
        assert 0 <= lost_ns < CHUNK_SPAN_NS, (i, lost_ns)
        assert recovery.summary.sequence_gaps == {'/clock': 0, '/padding': 0}
    writer.close()
    assert bag_problem(bag) is None


def test_recovery_at_every_cut_gives_a_valid_bag_with_a_prefix_of_the_messages(tmp_path):
    from rosbags.highlevel import AnyReader

    bag = tmp_path / 'full.mcap'
    writer, clock, pad = open_writer(bag, compression='lz4', chunk_span_ns=50 * TICK_NS)
    write_ticks(writer, clock, pad, 0, 400)
    writer.close()
    data = bag.read_bytes()
    seen_counts = set()
    for cut in range(20, len(data), max(1, len(data) // 37)):
        broken = tmp_path / 'cut.mcap'
        broken.write_bytes(data[:cut])
        out = tmp_path / f'rec{cut}.mcap'
        try:
            recovery = recover_bag(broken, out)
        except NothingToRecoverError:
            continue
        check_bag(out)
        with open(out, 'rb') as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            assert summary.statistics.message_count == recovery.messages
            ticks = [m.sequence - 1 for _, _, m in reader.iter_messages(topics=['/clock'])]
        assert ticks == list(range(len(ticks)))  # a prefix, in order, nothing invented
        assert {c.compression for c in summary.chunk_indexes} == {'lz4'}
        with AnyReader([out]) as reader:
            assert sum(1 for _ in reader.messages()) == recovery.messages
        counts = json.loads(counts_path(out).read_text())
        assert counts['recovered_from'] == str(broken) and counts['total'] == recovery.messages
        seen_counts.add(recovery.messages)
    assert len(seen_counts) >= 5  # the cuts fell in different chunks


def test_empty_garbage_and_truncated_bags_say_so_in_one_line(tmp_path):
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(b'not a bag at all\n' * 10)
    header_only = tmp_path / 'header.mcap'
    writer, clock, pad = open_writer(tmp_path / 'live.mcap')
    snapshot(tmp_path / 'live.mcap', header_only)
    write_ticks(writer, clock, pad, 0, 4000)
    truncated = snapshot(tmp_path / 'live.mcap', tmp_path / 'truncated.mcap')
    writer.close()
    assert 'is empty (0 bytes)' in bag_problem(empty)
    assert 'is not an MCAP bag' in bag_problem(garbage)
    assert 'no such file' in bag_problem(tmp_path / 'none.mcap')
    problem = bag_problem(truncated)
    assert 'is truncated' in problem and f'scripts/recover_bag.py {truncated}' in problem
    assert '\n' not in problem
    with pytest.raises(BagError, match='recover it with scripts/recover_bag.py'):
        run_summary.summarise(truncated, 'flat', 0.6, 2.0, 1.0)
    for bad in (empty, garbage):
        with pytest.raises(BagError):
            recover_bag(bad, tmp_path / 'x.mcap')
    with pytest.raises(NothingToRecoverError):
        recover_bag(header_only, tmp_path / 'y.mcap')


def run_script(name: str, *args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPTS / name), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_scripts_refuse_a_truncated_bag_in_one_line_and_recover_bag_fixes_it(tmp_path):
    writer, clock, pad = open_writer(tmp_path / 'live.mcap')
    write_ticks(writer, clock, pad, 0, 4000)
    bag = snapshot(tmp_path / 'live.mcap', tmp_path / 'run.mcap')
    writer.close()
    empty = tmp_path / 'empty.mcap'
    empty.write_bytes(b'')
    for name, args in (
        ('trim_bag.py', (bag, tmp_path / 'trimmed.mcap')),
        ('plot_bag.py', (bag,)),
        ('compare_downsteps.py', (bag,)),
        ('replay_bag.py', (bag,)),
    ):
        result = run_script(name, *args)
        assert result.returncode != 0, (name, result)
        assert 'Traceback' not in result.stderr, (name, result.stderr)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and 'is truncated' in lines[0], (name, result.stderr)
        assert 'recover_bag.py' in lines[0]
        result = run_script(name, empty, *args[1:])
        lines = result.stderr.strip().splitlines()
        assert result.returncode != 0 and len(lines) == 1 and 'is empty' in lines[0], result

    help_text = run_script('recover_bag.py', '--help')
    assert help_text.returncode == 0 and '--out' in help_text.stdout
    result = run_script('recover_bag.py', empty)
    assert result.returncode == 2 and 'is empty' in result.stderr, result
    assert 'Traceback' not in result.stderr
    result = run_script('recover_bag.py', bag)
    assert result.returncode == 0, result
    out = tmp_path / 'run-recovered.mcap'
    assert str(out) in result.stdout and bag_problem(out) is None
    assert last_clock_ns(out) >= 3999 * TICK_NS - CHUNK_SPAN_NS
    result = run_script('recover_bag.py', bag)  # the output exists now
    assert result.returncode == 2 and 'exists' in result.stderr


def test_sequence_gaps_count_a_missing_head(tmp_path):
    """A topic whose first recorded message has publisher sequence number 20 misses 19 (on
    main: 0 gaps, a bag missing the first 19 ticks looked complete)."""
    writer, clock, pad = open_writer(tmp_path / 'h.mcap')
    for seq in (20, 21, 23):
        writer.write(clock, clock_bytes(seq * TICK_NS), seq * TICK_NS, sequence=seq)
    writer.write(pad, bytes(8), 30 * TICK_NS, sequence=1)
    summary = writer.close()
    assert summary.sequence_gaps == {'/clock': 20, '/padding': 0}
    assert summary.head_missing == {'/clock': 19, '/padding': 0}
    saved = json.loads(counts_path(tmp_path / 'h.mcap').read_text())
    assert saved['head_missing'] == {'/clock': 19, '/padding': 0}
