"""Chunk building: a leaner equivalent of the ``mcap`` Writer's hot path, used only where it is exact.

:class:`LeanChunkBuilder` writes a message record with one struct pack; :class:`MessageRows` builds the
records of many publications' fixed-length messages at once with numpy and :func:`add_block` adds them,
with the other records between them, in one call; :func:`lean_chunks_ok` checks, once per process, that
with the installed ``mcap`` they write byte-identical chunks, indexes and files (else the recorder keeps
mcap's own builder and writes message by message). See docs/recording.md for what they save.
"""
from __future__ import annotations

import itertools
import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
from mcap._chunk_builder import ChunkBuilder
from mcap.opcode import Opcode
from mcap.records import Message, MessageIndex
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

__all__ = ['LeanChunkBuilder', 'MessageRows', 'Record', 'add_block', 'lean_chunks_ok']

Record = tuple[int, int, int, bytes]
"""A message record to write: ``(channel id, sequence, log time = publish time (ns), data)``."""

_HEADER = struct.Struct('<BQHIQQ')     # opcode, record length, channel id, sequence, log time, publish time


class _LeanMessageIndex(MessageIndex):
    """MessageIndex written with one pack (same bytes as mcap's); its records are ``(log time, offset)``
    tuples or, for a block of rows (:func:`add_block`), (n, 2) uint64 arrays of them."""

    def write(self, stream: Any) -> None:
        recs = self.records
        if any(isinstance(r, np.ndarray) for r in recs):
            data = np.concatenate([r if isinstance(r, np.ndarray) else np.array([r], dtype=np.uint64)
                                   for r in recs]).astype('<u8').tobytes()
        else:
            data = struct.pack(f'<{2 * len(recs)}Q', *itertools.chain.from_iterable(recs))
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(len(data))
        stream.write(data)
        stream.finish_record()


class LeanChunkBuilder(ChunkBuilder):
    """mcap's ChunkBuilder with a message record written in one pack (the Writer's hot path).

    Only used when :func:`lean_chunks_ok` finds it produces byte-identical chunks and indexes.
    """

    def index_of(self, channel_id: int) -> list[Any]:
        """The message index records ``(log time, offset)`` of a channel in this chunk (created if new)."""
        index = self.message_indices.get(channel_id)
        if index is None:
            index = self.message_indices[channel_id] = _LeanMessageIndex(channel_id=channel_id, records=[])
        return index.records

    def add_message(self, message: Message) -> None:
        t = message.log_time
        if self.num_messages == 0 or t < self.message_start_time:
            self.message_start_time = t
        self.message_end_time = max(self.message_end_time, t)
        out = self.record_writer._buffer
        self.index_of(message.channel_id).append((t, out.tell()))
        self.num_messages += 1
        data = message.data
        out.write(_HEADER.pack(Opcode.MESSAGE, 22 + len(data), message.channel_id, message.sequence, t,
                               message.publish_time))
        out.write(data)


class MessageRows:
    """The message records of one publication's fixed-length messages laid out as one row of bytes, built
    for n publications at once with numpy: per message its record header (opcode, length, channel id,
    sequence, log and publish time), then its data; the bytes mcap's Writer writes for them one by one.

    Args:
        channel_ids: the channel of each message, in row order.
        lengths: the length of each message's data (bytes).
    """

    _STAMPS = np.dtype([('sequence', '<u4'), ('log_time', '<u8'), ('publish_time', '<u8')])

    def __init__(self, channel_ids: Sequence[int], lengths: Sequence[int]) -> None:
        self.channel_ids = [int(c) for c in channel_ids]
        template = bytearray()
        self.record_offsets: list[int] = []
        """Where each message's record starts in a row."""
        self._data_offsets: list[int] = []
        stamp_bytes: list[int] = []
        for cid, length in zip(self.channel_ids, lengths, strict=True):
            self.record_offsets.append(len(template))
            template += _HEADER.pack(Opcode.MESSAGE, 22 + length, cid, 0, 0, 0)
            stamp_bytes.extend(range(len(template) - self._STAMPS.itemsize, len(template)))
            self._data_offsets.append(len(template))
            template += bytes(length)
        self.length = len(template)
        self._template = np.frombuffer(bytes(template), dtype=np.uint8)
        self._stamp_bytes = np.array(stamp_bytes, dtype=np.int64)

    def build(self, datas: Sequence[np.ndarray], sequences: np.ndarray, times: np.ndarray) -> np.ndarray:
        """(n, :attr:`length`) uint8: row i holds message k with data ``datas[k][i]`` (an (n, length_k)
        uint8 array each), sequence ``sequences[i, k]`` and log and publish time ``times[i, k]``."""
        n = len(times)
        rows = np.tile(self._template, (n, 1))
        for offset, data in zip(self._data_offsets, datas, strict=True):
            rows[:, offset:offset + data.shape[1]] = data
        stamps = np.empty((n, len(self.channel_ids)), dtype=self._STAMPS)
        stamps['sequence'] = sequences
        stamps['log_time'] = times
        stamps['publish_time'] = times
        rows[:, self._stamp_bytes] = stamps.view(np.uint8).reshape(n, -1)
        return rows


def add_block(writer: McapWriter, loose: Sequence[Sequence[Record]], rows: MessageRows | None = None,
              row_bytes: np.ndarray | None = None, times: np.ndarray | None = None) -> None:
    """Add n publications' rows (``row_bytes`` from ``rows.build`` with log times ``times``, (n, k)) to the
    writer's open chunk, the records ``loose[i]`` before row i and ``loose[n]`` after the last: what
    ``Writer.add_message`` does for each of their messages in that order (statistics, chunk, indexes)."""
    builder: LeanChunkBuilder = writer._Writer__chunk_builder
    stats = writer._Writer__statistics
    out = builder.record_writer._buffer
    offset = out.tell()
    counts = stats.channel_message_counts
    n = 0 if times is None else len(times)
    row_starts: list[int] = []
    loose_times: list[int] = []
    pack, write = _HEADER.pack, out.write
    view = memoryview(row_bytes.reshape(-1)) if n else memoryview(b'')
    length = rows.length if n else 0
    index_of = builder.index_of
    pending = 0             # rows not yet written: consecutive rows go to the chunk in one write
    for i, gap in enumerate(loose):
        if gap and pending < i:
            write(view[pending * length:i * length])
            pending = i
        for cid, seq, t, data in gap:
            index_of(cid).append((t, offset))
            write(pack(Opcode.MESSAGE, 22 + len(data), cid, seq, t, t))
            write(data)
            offset += 31 + len(data)
            counts[cid] += 1
            loose_times.append(t)
        if i < n:
            if i == 0:      # the rows' indexes and counts, made in the order their first messages come
                row_indices = [index_of(cid) for cid in rows.channel_ids]
                for cid in rows.channel_ids:
                    counts[cid] += n
            row_starts.append(offset)
            offset += length
    if pending < n:
        write(view[pending * length:n * length])
    if n:
        entries = np.empty((n, 2), dtype=np.uint64)
        starts = np.array(row_starts, dtype=np.uint64)
        for k, (index, record_offset) in enumerate(zip(row_indices, rows.record_offsets, strict=True)):
            entries[:, 0] = times[:, k]
            entries[:, 1] = starts + record_offset
            index.append(entries.copy())
        loose_times.extend((int(times.min()), int(times.max())))
    added = len(loose_times) - (2 if n else 0) + n * (len(rows.channel_ids) if n else 0)
    if not added:
        return
    first, last = min(loose_times), max(loose_times)
    if stats.message_count == 0 or first < stats.message_start_time:
        stats.message_start_time = first
    stats.message_end_time = max(last, stats.message_end_time)
    stats.message_count += added
    if builder.num_messages == 0 or first < builder.message_start_time:
        builder.message_start_time = first
    builder.message_end_time = max(last, builder.message_end_time)
    builder.num_messages += added
    writer._Writer__maybe_finalize_chunk()


_LEAN_OK: bool | None = None


def _add_block_ok() -> bool:
    """True if a file written with :func:`add_block` is byte-identical to one written message by message."""
    import io
    files = []
    lengths = (3, 0, 17)
    rows = MessageRows([1, 2, 3], lengths)
    t_rows = [50, 20, 20, 70]
    loose = [[(4, k, t + 1, bytes([k]) * (k + 1))] * (k % 2) for k, t in enumerate(t_rows)] + [[(4, 9, 5, b'z')]]
    datas = np.arange(len(t_rows) * sum(lengths), dtype=np.uint8).reshape(len(t_rows), -1)
    spans = list(zip(np.cumsum((0, *lengths[:-1])).tolist(), lengths, strict=True))
    for batched in (False, True):
        buf = io.BytesIO()
        w = McapWriter(buf, chunk_size=1 << 20, compression=CompressionType.NONE)
        w._Writer__chunk_builder = LeanChunkBuilder()
        w.start(profile='ros2', library='check')
        sid = w.register_schema('a/msg/B', 'ros2msg', b'float64 x')
        for cid in (1, 2, 3, 4):
            w.register_channel(f'/t{cid}', 'cdr', sid, {})
        if batched:
            times = np.repeat(np.array(t_rows, dtype=np.uint64)[:, None], len(lengths), axis=1)
            times[:, 0] += 3                            # a message of the row at a time of its own
            sequences = np.arange(7, 7 + len(lengths))[None] + np.arange(len(t_rows))[:, None]
            parts = [datas[:, start:start + length] for start, length in spans]
            add_block(w, loose, rows, rows.build(parts, sequences, times), times)
        else:
            for i, gap in enumerate(loose):
                for cid, seq, t, data in gap:
                    w.add_message(cid, log_time=t, data=data, publish_time=t, sequence=seq)
                if i < len(t_rows):
                    for k, (start, length) in enumerate(spans):
                        t = t_rows[i] + (3 if k == 0 else 0)
                        w.add_message(k + 1, log_time=t, data=datas[i, start:start + length].tobytes(),
                                      publish_time=t, sequence=7 + k + i)
        w.finish()
        files.append(buf.getvalue())
    return files[0] == files[1]


def lean_chunks_ok() -> bool:
    """True if the lean builder writes exactly what mcap's own ChunkBuilder writes (this mcap version)."""
    global _LEAN_OK
    if _LEAN_OK is None:
        try:
            from mcap.data_stream import RecordBuilder
            ref, lean = ChunkBuilder(), LeanChunkBuilder()
            for i, data in enumerate((b'abc', b'', bytes(range(40)), b'x' * 9)):
                for b in (ref, lean):
                    b.add_message(Message(channel_id=1 + i % 2, log_time=100 - i, data=data,
                                          publish_time=7 * i, sequence=i))
            same = (ref.message_start_time, ref.message_end_time, ref.num_messages) == \
                (lean.message_start_time, lean.message_end_time, lean.num_messages)
            for cid in (1, 2):
                a, b = RecordBuilder(), RecordBuilder()
                ref.message_indices[cid].write(a)
                lean.message_indices[cid].write(b)
                same = same and a.end() == b.end()
            _LEAN_OK = same and ref.end() == lean.end() and _add_block_ok()
        except Exception:  # noqa: BLE001 (another mcap version: use its own builder)
            _LEAN_OK = False
    return _LEAN_OK
