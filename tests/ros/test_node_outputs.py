"""NodeOutputs' 3D view with rerun=save alone: logged in batches of SAVE_BATCH_FRAMES snapshots,
so the .rrd holds few chunks (rerun's file sink keeps an in-memory footer entry per chunk until
the file is closed: the node's memory grows with the number of chunks, not with the data), and
holds what the sink's default small batches hold: the same entities, every snapshot and sample."""

from __future__ import annotations

import math
from collections import Counter

from railsim_node.ros.instrument_messages import build_simulation
from railsim_node.ros.node_outputs import SAVE_BATCH_FRAMES, NodeOutputs, SinkSettings
from railsim_node.ros.topics import load_topic_map
from railsim_node.sim import load_scenario
from railsim_node.viz.rerun_sink import RerunSink
from railsim_node.viz.rrd import _chunks, open_rrd

CHUNK_STEPS = 200  # 2 ms of sim time per node chunk: a node far behind real time
SNAPSHOTS_PER_CHUNK = 4  # 2 ms at the default 2 kHz
CHUNKS = math.ceil(1.2 * SAVE_BATCH_FRAMES / SNAPSHOTS_PER_CHUNK)  # a batch and a part


class _Unheard:
    def publish(self, msg) -> None:
        pass


def _settings(rrd) -> SinkSettings:
    return SinkSettings(record_path="", record_topics="", record_compression="zstd", record_split_size_mb=0.0,
                        record_split_duration_s=0.0, record_flush_interval_s=1.0, rerun="save",
                        rerun_path=str(rrd), rerun_url="", rerun_bind="127.0.0.1:9876", rerun_scale=50.0,
                        rerun_calm_every=1)


def _rows(path) -> Counter:
    """Rows per entity of an .rrd's temporal chunks."""
    rows = Counter()
    for c in _chunks(open_rrd(path)):
        if not c.is_static:
            rows[c.entity_path.lstrip("/")] += c.num_rows
    return rows


def test_saved_view_is_logged_in_few_large_chunks(tmp_path):
    sim, builder = build_simulation(load_scenario(None, ["solver.dt_s=1e-05"]), load_topic_map(None), "")
    out = NodeOutputs(_settings(tmp_path / "v.rrd"), builder, lambda cls, topic, qos: _Unheard())
    out.open_sinks(sim)
    small = RerunSink(tmp_path / "small.rrd", sim)  # the sink's default batches, fed the same blocks
    snapshots = 0
    for _ in range(CHUNKS):
        block = sim.step(CHUNK_STEPS)
        snapshots += len(block.fields)
        out.publish_block(block)
        small.write(block)
    out.close_sinks()
    small.close()
    rail = [c for c in _chunks(open_rrd(tmp_path / "v.rrd")) if c.entity_path.lstrip("/") == "world/rail" and not c.is_static]
    assert sum(c.num_rows for c in rail) == snapshots  # every snapshot drawn
    assert snapshots > SAVE_BATCH_FRAMES and len(rail) <= math.ceil(snapshots / SAVE_BATCH_FRAMES), len(rail)
    rows = _rows(tmp_path / "v.rrd")
    assert rows == _rows(tmp_path / "small.rrd") and len(rows) > 10  # same entities, same rows
