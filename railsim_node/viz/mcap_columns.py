"""Float64 fields of many messages of an MCAP file as numpy columns, block by block.

A passage holds millions of instrument samples (30 s at 50 kHz is 1.5 million messages per
topic); decoding them one by one with rclpy or mcap's Python reader costs tens of microseconds
each. Every message of one instrument topic has the same layout (a stamped type whose fields after
the header are fixed: WrenchStamped, Vector3Stamped, Imu), so a block of them is read at once: the
chunk is decompressed, the chunk's message index gives each message's offset, numpy gathers the
records into a (n, length) byte array, and the stamp and the fields are read at the offsets a
template message shows (`recording.cdr.TemplateEncoder.decode`). The template is the channel's
first message as rclpy decodes it, so its frame_id (the only variable-length part) fixes the
layout; a message of another length is decoded by rclpy. A file without chunk indexes is read in
order by mcap's reader, in blocks of the same kind.
"""

from __future__ import annotations

import importlib
import struct
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..recording.cdr import TemplateEncoder

_MESSAGE_OPCODE = 0x05
# A message record: opcode (1), record length (8), channel id (2), sequence (4), log time (8),
# publish time (8), then the message data.
_DATA_START = 1 + 8 + 2 + 4 + 8 + 8
_RECORD_FIXED = 2 + 4 + 8 + 8
_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, record length, channel id, records' byte length
PLAIN_BLOCK = 20_000  # messages per block of a file read without its index


@dataclass(frozen=True)
class Column:
    """The float64 fields (paths into the message, e.g. "wrench.force.z") to read from one topic."""

    topic: str
    fields: tuple[str, ...]


def message_class(type_name: str):
    pkg, _, name = type_name.partition("/msg/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _get_path(msg, path: str) -> float:
    for part in path.split("."):
        msg = getattr(msg, part)
    return float(msg)


class _ChannelDecoder:
    """Stamps (ns) and fields of one channel's messages: in bulk for its first message's length."""

    def __init__(self, type_name: str, fields: tuple[str, ...], first: bytes):
        from rclpy.serialization import deserialize_message

        self._deserialize = deserialize_message
        self._cls = message_class(type_name)
        self.fields = fields
        self.length = len(first)
        self._template = TemplateEncoder(type_name, deserialize_message(first, self._cls), fields)

    def rows(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._template.decode(rows)

    def each(self, datas: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
        msgs = [self._deserialize(bytes(d), self._cls) for d in datas]
        stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs], np.int64)
        values = np.array([[_get_path(m, f) for f in self.fields] for m in msgs], float).reshape(len(msgs), -1)
        return stamps, values


def _message_offsets(fh, index_offset: int) -> np.ndarray:
    """Offsets (into the decompressed chunk) of one channel's messages, from its message index."""
    fh.seek(index_offset)
    _, _, _, records_length = _INDEX_HEAD.unpack(fh.read(_INDEX_HEAD.size))
    return np.frombuffer(fh.read(records_length), dtype="<u8").reshape(-1, 2)[:, 1].astype(np.int64)


def _gather(data: np.ndarray, offsets: np.ndarray) -> np.ndarray | list[bytes]:
    """The messages at `offsets` of a decompressed chunk: one (n, length) array when they all have
    one length, else a list of their bytes."""
    if not np.all(data[offsets] == _MESSAGE_OPCODE):
        raise ValueError("a message index points outside a message record")
    record_lengths = np.lib.stride_tricks.sliding_window_view(data, 8)[offsets + 1]
    lengths = np.ascontiguousarray(record_lengths).view("<u8")[:, 0].astype(np.int64) - _RECORD_FIXED
    if np.all(lengths == lengths[0]):  # rows of a strided view: no (n, length) index array
        return np.lib.stride_tricks.sliding_window_view(data, int(lengths[0]))[offsets + _DATA_START]
    return [data[o + _DATA_START:o + _DATA_START + n].tobytes() for o, n in zip(offsets, lengths)]


def _indexed_blocks(fh, summary, wanted: set[int]) -> Iterator[tuple[int, np.ndarray | list[bytes]]]:
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk
    from mcap.stream_reader import get_chunk_data_stream

    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        ids = [cid for cid in ci.message_index_offsets if cid in wanted]
        if not ids:
            continue
        fh.seek(ci.chunk_start_offset + 1 + 8)
        stream, length = get_chunk_data_stream(Chunk.read(ReadDataStream(fh)))
        data = np.frombuffer(stream.read(length), dtype=np.uint8)
        for cid in ids:
            offsets = _message_offsets(fh, ci.message_index_offsets[cid])
            if offsets.size:
                yield cid, _gather(data, offsets)


def _plain_blocks(reader, summary, wanted: set[int]) -> Iterator[tuple[int, list[bytes]]]:
    pending: dict[int, list[bytes]] = {cid: [] for cid in wanted}
    topics = [summary.channels[cid].topic for cid in wanted]
    for _, channel, message in reader.iter_messages(topics=topics, log_time_order=False):
        block = pending[channel.id]
        block.append(message.data)
        if len(block) >= PLAIN_BLOCK:
            yield channel.id, block
            pending[channel.id] = []
    for cid, block in pending.items():
        if block:
            yield cid, block


def _uniform_rows(datas: list[bytes], length: int) -> np.ndarray | None:
    if all(len(d) == length for d in datas):
        return np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), length)
    return None


def iter_columns(fh, reader, summary, columns: list[Column]) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """(topic, stamps_ns (n,), values (n, fields)) per block of each column's messages, in file
    order (blocks of one topic in time order for a file written in time order)."""
    by_topic = {c.topic: c for c in columns}
    channels = {cid: ch for cid, ch in summary.channels.items() if ch.topic in by_topic}
    decoders: dict[int, _ChannelDecoder] = {}
    blocks = (_indexed_blocks(fh, summary, set(channels)) if summary.chunk_indexes
              else _plain_blocks(reader, summary, set(channels)))
    for cid, block in blocks:
        channel = channels[cid]
        first = bytes(block[0]) if isinstance(block, list) else block[0].tobytes()
        decoder = decoders.get(cid)
        if decoder is None:
            type_name = summary.schemas[channel.schema_id].name
            decoder = decoders[cid] = _ChannelDecoder(type_name, by_topic[channel.topic].fields, first)
        if isinstance(block, list):
            rows = _uniform_rows(block, decoder.length)
            stamps, values = decoder.rows(rows) if rows is not None else decoder.each(block)
        elif block.shape[1] == decoder.length:
            stamps, values = decoder.rows(block)
        else:
            stamps, values = decoder.each([r.tobytes() for r in block])
        yield channel.topic, stamps, values
