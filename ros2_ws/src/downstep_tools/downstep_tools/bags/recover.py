"""Bags whose writer died: what is wrong with a bag file (one line), and its recovery into a
valid indexed MCAP (pure: no ROS).

A recorder killed without closing its bag leaves the MCAP header, whole chunks (BagWriter
writes the open chunk out every CHUNK_SPAN_NS of log time or chunk_size bytes) and perhaps the
start of one more, but no summary, index or footer. `recover_bag` reads the complete records in
file order, stops at the first one the file cuts short (or whose chunk does not decompress or
fails its CRC), and writes every message it got, with its schema, channel metadata, times and
sequence number unchanged, to a new bag through BagWriter (summary, chunk and message indexes,
`<bag>.counts.json` with the sequence gaps).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import io
import os
from pathlib import Path
import struct

from .bag_writer import BagSummary, BagWriter

MAGIC = b'\x89MCAP0\r\n'
RECOVER_SCRIPT = 'scripts/recover_bag.py'
_OP_HEADER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x01, 0x03, 0x04, 0x05, 0x06
_OP_DATA_END, _OP_FOOTER = 0x0F, 0x02


class BagError(ValueError):
    """A bag file that cannot be read as it is; the message is one line for the user."""


class NothingToRecoverError(BagError):
    """An MCAP bag without a single complete message (its recorder died before its first
    chunk)."""


def bag_problem(path: str | os.PathLike) -> str | None:
    """Why `path` is not a complete MCAP bag, in one line; None when it starts and ends with
    the MCAP magic (a closed bag)."""
    path = Path(path)
    if not path.exists():
        return f'{path} not found (no such file)'
    if path.is_dir():
        return f'{path} is a folder, not an MCAP bag'
    size = path.stat().st_size
    if size == 0:
        return f'{path} is empty (0 bytes): its recorder wrote nothing'
    with open(path, 'rb') as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            return f'{path} is not an MCAP bag (no MCAP magic at its start)'
        f.seek(max(0, size - len(MAGIC)))
        tail = f.read(len(MAGIC))
    if size < 2 * len(MAGIC) or tail != MAGIC:
        return (
            f'{path} is truncated: no MCAP summary or footer (its recorder did not close it); '
            f'recover it with {RECOVER_SCRIPT} {path}'
        )
    return None


def check_bag(path: str | os.PathLike) -> Path:
    """`path` if it is a complete bag, else BagError with `bag_problem`'s line."""
    problem = bag_problem(path)
    if problem is not None:
        raise BagError(problem)
    return Path(path)


@dataclass
class Recovery:
    """What `recover_bag` got out of a bag."""

    source: str
    output: str
    messages: int  # messages recovered [-]
    chunks: int  # complete chunks read [-]
    bytes_read: int  # bytes of complete records [bytes]
    bytes_dropped: int  # bytes after the last complete record (the cut chunk) [bytes]
    stopped_because: str  # why reading stopped: 'end of file', 'cut record', 'bad chunk: ...'
    summary: BagSummary

    def describe(self) -> str:
        s = self.summary
        span = (
            'no messages'
            if s.start_time_ns is None
            else f'log time {s.start_time_ns * 1e-9:.3f}-{s.end_time_ns * 1e-9:.3f} s'
        )
        return (
            f'recovered {self.messages} messages on {len(s.counts)} topics from {self.chunks} '
            f'chunks ({span}) into {self.output}; {self.bytes_dropped} bytes after the last '
            f'complete record dropped ({self.stopped_because})'
        )


def _records(data: io.BufferedReader, size: int, start: int):
    """(opcode, body, offset after) of each complete top-level record from `start`; ends with
    (None, reason, offset) at the first cut one or the end of the file."""
    offset = start
    while True:
        if offset == size:
            yield None, 'end of file', offset
            return
        head = data.read(9)
        if len(head) < 9:
            yield None, 'cut record', offset
            return
        opcode, length = struct.unpack('<BQ', head)
        if length > size - offset - 9:
            yield None, 'cut record', offset
            return
        body = data.read(length)
        offset += 9 + length
        yield opcode, body, offset


def _chunk_records(body: bytes) -> tuple[str, list]:
    """The compression of one chunk and the records inside it (decompressed, CRC checked)."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk

    chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
    return chunk.compression, breakup_chunk(chunk, validate_crc=True)


def _parse(opcode: int, body: bytes):
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Message, Schema

    stream = ReadDataStream(io.BytesIO(body))
    if opcode == _OP_SCHEMA:
        return Schema.read(stream)
    if opcode == _OP_CHANNEL:
        return Channel.read(stream)
    return Message.read(stream, len(body))


COMPRESSION_NAMES = {'zstd': 'zstd', 'lz4': 'lz4', '': 'none'}


def recover_bag(
    source: str | os.PathLike,
    output: str | os.PathLike,
    progress: Callable[[int, int], None] | None = None,
    chunk_size: int = 4 * 1024 * 1024,
) -> Recovery:
    """Rebuild `source` (a bag without its summary) into `output`, a complete indexed MCAP
    with `<output>.counts.json`; `progress(bytes_done, bytes_total)` after each chunk.

    BagError (one line) when `source` is no MCAP (empty, another format) or holds no complete
    chunk or message; a complete bag is recovered too (its data section copied).
    """
    from mcap.records import Channel, Message, Schema

    source, output = Path(source), Path(output)
    problem = bag_problem(source)
    if problem is not None and ' is truncated' not in problem:
        raise BagError(problem)
    if output.resolve() == source.resolve():
        raise BagError(f'the output {output} is the bag to recover; give another --out')
    size = source.stat().st_size
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    out_ids: dict[int, int] = {}
    writer: BagWriter | None = None
    n_messages = n_chunks = 0
    offset = len(MAGIC)
    stopped = 'end of file'

    def take(record) -> None:
        nonlocal writer, n_messages
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                return  # no channel record: not decodable, not recoverable
            if writer is None:
                writer = BagWriter(output, compression=compression, chunk_size=chunk_size)
            if record.channel_id not in out_ids:
                schema = schemas.get(channel.schema_id)
                out_ids[record.channel_id] = writer.copy_channel(
                    channel.topic,
                    schema.name if schema else '',
                    schema.encoding if schema else '',
                    schema.data if schema else b'',
                    channel.metadata,
                )
            writer.write(
                out_ids[record.channel_id],
                record.data,
                record.log_time,
                record.publish_time,
                record.sequence,
            )
            n_messages += 1

    compression = 'auto'
    with open(source, 'rb') as data:
        data.seek(len(MAGIC))
        for opcode, body, end in _records(data, size, len(MAGIC)):
            if opcode is None:
                stopped = body
                break
            if opcode in (_OP_DATA_END, _OP_FOOTER):
                offset = end
                stopped = 'end of the data section'
                break
            if opcode == _OP_CHUNK:
                try:
                    kind, records = _chunk_records(body)
                except Exception as exc:  # noqa: BLE001 - a damaged chunk ends the recovery
                    stopped = f'bad chunk at byte {offset}: {type(exc).__name__}'
                    break
                if n_chunks == 0:
                    compression = COMPRESSION_NAMES.get(kind, 'auto')  # as the recorder wrote
                n_chunks += 1
                for record in records:
                    take(record)
                if progress is not None:
                    progress(end, size)
            elif opcode in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
                try:
                    take(_parse(opcode, body))
                except Exception as exc:  # noqa: BLE001
                    stopped = f'bad record at byte {offset}: {type(exc).__name__}'
                    break
            offset = end
    if writer is None:
        raise NothingToRecoverError(
            f'{source}: no complete message to recover ({n_chunks} complete chunks, '
            f'{size} bytes; its recorder died before writing its first chunk)'
        )
    summary = writer.close(
        recovered_from=str(source),
        recovered_chunks=n_chunks,
        recovered_bytes_dropped=size - offset,
    )
    return Recovery(
        source=str(source),
        output=str(output),
        messages=n_messages,
        chunks=n_chunks,
        bytes_read=offset,
        bytes_dropped=size - offset,
        stopped_because=stopped,
        summary=summary,
    )


def recovered_path(bag: str | os.PathLike) -> Path:
    """`recover_bag.py`'s default output: `<stem>-recovered.mcap` beside the bag."""
    bag = Path(bag)
    return bag.with_name(f'{bag.stem}-recovered.mcap')
