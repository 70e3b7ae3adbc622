"""The memory a recording keeps per MCAP chunk until it is closed (recording/chunk_indexes.py), and
that keeping it packed leaves the file exactly what mcap's own Writer writes."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import ChunkIndex
from mcap.writer import Writer

from railsim_node.recording import chunk_indexes
from railsim_node.recording.writer import BagWriter
from railsim_node.ros.topics import load_topic_map

SETTLE_CHUNKS = 20     # the first chunks allocate what stays constant (counters, caches)
MEASURED_CHUNKS = 400
# Measured with the 26 channels below: 387 B per chunk packed (the record: 77 B + 10 B per
# channel, plus the buffer's over-allocation), 2370 B with mcap's ChunkIndex objects.
MAX_RETAINED_B_PER_CHUNK = 500


def node_topics(wheels: int = 3) -> dict[str, tuple[str, object]]:
    """topic -> (type, QoS) of the node's topic map for a train of `wheels` wheels and one
    observed sleeper: every channel a chunk of the node's recording holds."""
    topics = {}
    for spec in load_topic_map().enabled():
        for wheel in range(wheels):
            for layer in (1, 2, 3):
                name = spec.name.format(wheel=wheel, sleeper=4, layer=layer)
                topics[name] = (spec.type, spec.qos_profile())
    return topics


def write_chunks(bag: BagWriter, topics, chunks: int, first_chunk: int = 0) -> None:
    """One message per channel per chunk (a chunk every flush interval), then flush."""
    for chunk in range(first_chunk, first_chunk + chunks):
        for k, topic in enumerate(topics):
            bag.write(topic, bytes([chunk % 256, k]) * 12, (chunk * len(topics) + k) * 1000)
        bag.flush()


def open_bag(path: Path, topics, **options) -> BagWriter:
    bag = BagWriter(path, metadata={"railsim": {"railsim_version": "test"}}, **options)
    for topic, (type_name, qos) in topics.items():
        bag.add_topic(topic, type_name, [qos])
    bag.add_attachment("table.csv", b"a,b\n1,2\n", "text/csv")
    return bag


def retained_bytes_per_chunk(path: Path) -> float:
    topics = node_topics()
    bag = open_bag(path, topics)
    write_chunks(bag, topics, SETTLE_CHUNKS)
    tracemalloc.start()
    try:
        before = tracemalloc.take_snapshot()
        write_chunks(bag, topics, MEASURED_CHUNKS, SETTLE_CHUNKS)
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    bag.close()
    not_tracemalloc = [tracemalloc.Filter(False, tracemalloc.__file__)]
    diff = after.filter_traces(not_tracemalloc).compare_to(before.filter_traces(not_tracemalloc), "filename")
    return sum(d.size_diff for d in diff) / MEASURED_CHUNKS


def test_node_topics_are_a_realistic_channel_count():
    assert len(node_topics()) == 26


def test_retained_bytes_per_chunk_are_small(tmp_path, monkeypatch):
    packed = retained_bytes_per_chunk(tmp_path / "packed.mcap")
    assert 0 < packed < MAX_RETAINED_B_PER_CHUNK
    monkeypatch.setattr(chunk_indexes, "install", lambda writer: None)  # mcap's own ChunkIndex list
    stock = retained_bytes_per_chunk(tmp_path / "stock.mcap")
    assert stock > 5 * packed, (stock, packed)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_file_is_byte_identical_to_mcaps_own(tmp_path, monkeypatch, compression):
    topics = node_topics()
    sparse = dict(list(topics.items())[::3])  # chunks without some channels too

    def write(path: Path) -> bytes:
        with open_bag(path, topics, compression=compression, chunk_size=2048) as bag:
            write_chunks(bag, topics, 30)
            write_chunks(bag, sparse, 30, 30)
        return path.read_bytes()

    packed = write(tmp_path / "packed" / "run.mcap")  # one name: the rosbag2 metadata holds it
    monkeypatch.setattr(chunk_indexes, "install", lambda writer: None)
    stock = write(tmp_path / "stock" / "run.mcap")
    assert packed == stock
    with open(tmp_path / "packed" / "run.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert len(summary.chunk_indexes) > 60  # the flushes and the 2 kB chunk size both cut chunks
    assert summary.statistics.chunk_count == len(summary.chunk_indexes)
    assert summary.statistics.message_count == 30 * len(topics) + 30 * len(sparse)


def test_mcaps_writer_keeps_its_chunk_indexes_where_install_replaces_them(tmp_path):
    """Fails when a new mcap version renames or stops using the list `install` replaces."""
    with open(tmp_path / "stock.mcap", "wb") as f:
        writer = Writer(f)
        writer.start()
        channel = writer.register_channel("/a", "cdr", 0)
        for t in range(3):
            writer.add_message(channel, t, b"x", t)
            writer.flush()
        kept = getattr(writer, chunk_indexes.WRITER_ATTRIBUTE)
        assert isinstance(kept, list) and len(kept) == 3 and all(isinstance(i, ChunkIndex) for i in kept)
        writer.finish()
    with open(tmp_path / "packed.mcap", "wb") as f:
        writer = Writer(f)
        packed = chunk_indexes.install(writer)
        assert getattr(writer, chunk_indexes.WRITER_ATTRIBUTE) is packed
        writer.start()
        channel = writer.register_channel("/a", "cdr", 0)
        for t in range(3):
            writer.add_message(channel, t, b"x", t)
            writer.flush()
        assert len(packed) == 3
        writer.finish()
    assert (tmp_path / "packed.mcap").read_bytes() == (tmp_path / "stock.mcap").read_bytes()


def test_install_refuses_a_writer_that_already_has_chunks(tmp_path):
    with open(tmp_path / "f.mcap", "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.add_message(writer.register_channel("/a", "cdr", 0), 0, b"x", 0)
        writer.flush()
        with pytest.raises(RuntimeError, match="chunk_indexes.py"):
            chunk_indexes.install(writer)
