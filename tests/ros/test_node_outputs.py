"""NodeOutputs' 3D view with rerun=save alone: logged in batches of SAVE_BATCH_FRAMES snapshots,
so the .rrd holds few chunks (rerun's file sink keeps an in-memory footer entry per chunk until
the file is closed: the node's memory grows with the number of chunks, not with the data), and
holds what the sink's default small batches hold: the same entities, every snapshot and sample."""

from __future__ import annotations

import math
import subprocess
import sys
from collections import Counter
from pathlib import Path

from railsim_node.ros.instrument_messages import build_simulation
from railsim_node.ros.node_outputs import SAVE_BATCH_FRAMES, NodeOutputs, SinkSettings
from railsim_node.ros.topics import load_topic_map
from railsim_node.sim import load_scenario
from railsim_node.viz.rerun_sink import RerunSink
from railsim_node.recording.reader import Recording
from railsim_node.viz.rrd import _chunks, open_rrd, rrd_time_range

RERUN = Path(sys.executable).with_name("rerun")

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


def _split_settings(mcap, rrd="") -> SinkSettings:
    return SinkSettings(record_path=str(mcap), record_topics="", record_compression="zstd", record_split_size_mb=0.0,
                        record_split_duration_s=0.01, record_flush_interval_s=1.0, rerun="save",
                        rerun_path=str(rrd), rerun_url="", rerun_bind="127.0.0.1:9876", rerun_scale=50.0,
                        rerun_calm_every=1)


def _run_split(tmp_path, settings: SinkSettings, seconds: float = 0.035, appears: Path | None = None,
               warnings: list | None = None) -> tuple[list, int]:
    """Run the node's outputs for `seconds`; `appears` is made by someone else after the start."""
    sim, builder = build_simulation(load_scenario(None, ["solver.dt_s=1e-05"]), load_topic_map(None), "")
    out = NodeOutputs(settings, builder, lambda cls, topic, qos: _Unheard(),
                      warn=(warnings if warnings is not None else []).append)
    out.open_sinks(sim)
    if appears is not None:
        appears.write_bytes(b"someone else's")
    snapshots = 0
    for _ in range(round(seconds / (CHUNK_STEPS * 1e-5))):
        block = sim.step(CHUNK_STEPS)
        snapshots += len(block.fields)
        out.publish_block(block)
    mcaps = list(out.recorder.paths)
    out.close_sinks()
    return mcaps, snapshots


def test_a_split_recordings_view_splits_with_it_file_for_file(tmp_path):
    """record_split_duration_s with rerun=save: every MCAP gets its .rrd (same name), each closed
    whole, covering the same span of sim time to within one node chunk, with every snapshot drawn
    once across them and one recording id (a viewer opening them together shows one run)."""
    mcaps, snapshots = _run_split(tmp_path, _split_settings(tmp_path / "run.mcap"))
    assert len(mcaps) == 4, mcaps  # 0.035 s in 0.01 s files
    rrds = [Path(p).with_suffix(".rrd") for p in mcaps]
    assert sorted(tmp_path.glob("*.rrd")) == sorted(rrds)
    drawn, ids = 0, set()
    for mcap, rrd in zip(mcaps, rrds):
        reader = open_rrd(rrd)
        chunks = list(_chunks(reader))
        assert any(c.is_static for c in chunks)  # each file has the fixed geometry
        drawn += sum(c.num_rows for c in chunks if c.entity_path.lstrip("/") == "world/rail" and not c.is_static)
        ids |= {store.recording_id for store in reader.recordings()}
        t0, t1 = rrd_time_range(rrd)
        stamps = [m.log_time / 1e9 for m in Recording(mcap).messages(topics=["/railsim/wheel_0/contact_force"])]
        assert abs(t0 - stamps[0]) <= CHUNK_STEPS * 1e-5 + 1e-9 and abs(t1 - stamps[-1]) <= CHUNK_STEPS * 1e-5 + 1e-9
        verify = subprocess.run([str(RERUN), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120)
        assert verify.returncode == 0, verify.stderr  # closed with its footer
    assert drawn == snapshots
    assert len(ids) == 1
    # each file has the whole default blueprint (the scene sends it through one kept blueprint
    # stream, whose memory sink set_sinks drains: the files after the first would lack it if
    # that sink were not fresh for each)
    layouts = [_blueprint_entities(rrd) for rrd in rrds]
    assert "/viewport" in layouts[0] and all(layout == layouts[0] for layout in layouts), layouts


def _blueprint_entities(rrd: Path) -> list[str]:
    """The entity paths of the file's blueprint, each view's and container's id as `*` (the
    scene builds the blueprint anew for each file, with new ids)."""
    import re
    reader = open_rrd(rrd)
    [blueprint] = reader.blueprints()
    paths = {c.entity_path for c in reader.stream(store=blueprint).to_chunks()}
    return sorted(re.sub(r"/[0-9a-f]{8}-[0-9a-f-]{27}", "/*", path) for path in paths)


def test_a_split_view_with_its_own_name_numbers_its_files(tmp_path):
    mcaps, _ = _run_split(tmp_path, _split_settings(tmp_path / "run.mcap", tmp_path / "view.rrd"), seconds=0.025)
    assert sorted(p.name for p in tmp_path.glob("*.rrd")) == [f"view_{i}.rrd" for i in range(len(mcaps))]


def test_a_split_view_never_replaces_a_file_made_during_the_run(tmp_path):
    warnings = []
    taken = tmp_path / "run_1.rrd"
    mcaps, snapshots = _run_split(tmp_path, _split_settings(tmp_path / "run.mcap"), seconds=0.025, appears=taken,
                                  warnings=warnings)
    assert len(mcaps) == 3 and taken.read_bytes() == b"someone else's"
    assert len(warnings) == 1 and str(taken) in warnings[0] and "run_0.rrd" in warnings[0], warnings
    drawn = sum(c.num_rows for rrd in (tmp_path / "run_0.rrd", tmp_path / "run_2.rrd") for c in _chunks(open_rrd(rrd))
                if c.entity_path.lstrip("/") == "world/rail" and not c.is_static)
    assert drawn == snapshots  # the second part's snapshots went on in the first file
