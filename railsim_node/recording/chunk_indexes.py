"""The chunk indexes of an MCAP file being written, kept as the bytes the summary will hold.

mcap's `Writer` (1.6) keeps one `ChunkIndex` dataclass per finished chunk until `finish()` writes
the summary: 1.5 kB of Python objects per chunk with the 16 channels of a one-wheel node, 2.4 kB
with 26 (a dict of message-index offsets, boxed ints), and `Recorder` finishes a chunk at least
every `flush_interval_s` of sim time, so a long recording grows by that per chunk. `PackedChunkIndexes` takes its place and
serializes each index the moment it is appended, with mcap's own `ChunkIndex.write`, into one
byte buffer (77 B plus 10 B per channel per chunk); `finish()` copies those bytes into the
summary, so the file is the same byte for byte.

The Writer has no public seam for this: `install` replaces its private list, and this module is the
only place that knows its name. `Writer.finish` only iterates the list and each item's `write`;
`__finalize_chunk` only appends fully built indexes. tests/recording/test_chunk_indexes.py fails if
a new mcap version changes either.
"""

from __future__ import annotations

import struct
from typing import Iterator

from mcap.data_stream import RecordBuilder
from mcap.records import ChunkIndex
from mcap.writer import Writer

# mcap.writer.Writer's `self.__chunk_indices: List[ChunkIndex]`, name-mangled.
WRITER_ATTRIBUTE = "_Writer__chunk_indices"
_RECORD_HEADER = struct.Struct("<BQ")  # opcode, length of the record's content


class _SerializedRecord:
    """One record already serialized: what `Writer.finish` calls `write(builder)` on."""

    __slots__ = ("data",)

    def __init__(self, data: bytes):
        self.data = data

    def write(self, builder: RecordBuilder) -> None:
        builder.write(self.data)


class PackedChunkIndexes:
    """A stand-in for the Writer's list of ChunkIndex: `append` serializes, iteration yields
    records that write those bytes."""

    def __init__(self) -> None:
        self._records = bytearray()
        self._count = 0

    def append(self, index: ChunkIndex) -> None:
        builder = RecordBuilder()
        index.write(builder)
        self._records += builder.end()
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[_SerializedRecord]:
        offset = 0
        while offset < len(self._records):
            _, length = _RECORD_HEADER.unpack_from(self._records, offset)
            end = offset + _RECORD_HEADER.size + length
            yield _SerializedRecord(bytes(self._records[offset:end]))
            offset = end


def install(writer: Writer) -> PackedChunkIndexes | None:
    """Make `writer` keep its chunk indexes packed; before its first chunk is finished. None, and
    the writer left as it is, where its mcap version keeps them otherwise: the file is the same,
    only the memory per chunk is mcap's (the test of this module fails on such a version, so it
    is noticed, while a user's recording still works)."""
    current = getattr(writer, WRITER_ATTRIBUTE, None)
    if not isinstance(current, list):
        return None
    if current:
        raise RuntimeError(f"mcap's Writer {WRITER_ATTRIBUTE} already holds chunk indexes: "
                           f"railsim_node/recording/chunk_indexes.py installs before the first chunk")
    packed = PackedChunkIndexes()
    setattr(writer, WRITER_ATTRIBUTE, packed)
    return packed
