"""Memory growth of one output sink per simulated second, in-process (no ROS, no node).

    .venv/bin/python benchmarks/sink_memory.py view [--min-batch-frames 20] [--no-footer] [--sim-s 10]
    .venv/bin/python benchmarks/sink_memory.py recording [--sim-s 10]

The core steps in --chunk-steps chunks (1500 at dt 1e-5: what the node runs per 0.1 s tick at a
real-time factor of 0.15) and feeds one sink: `view` the rerun .rrd (RerunSink, rerun=save),
`recording` the MCAP (Recorder, the node's topics and bytes). Printed: the process's anonymous
memory (RssAnon) from the second simulated second on and its slope per simulated second, and how
many chunks the file got per simulated second (.rrd messages, or MCAP chunks). --no-footer: the
.rrd without rerun's footer (`FileSink(write_footer=False)`), to tell the footer's share apart.
"""

from __future__ import annotations

import argparse
import struct
import sys
import tempfile
from pathlib import Path

import numpy as np

from railsim_node.sim import Simulation, load_scenario

SETTLE_S = 2.0  # sim time before the slope is fitted (JIT, first allocations)


def _anon_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("RssAnon:")) / 1024


def _rrd_messages(path: Path) -> int:
    """Messages of an .rrd stream (see viz/rrd.py for the framing): one per chunk, plus a few."""
    size, count, offset = path.stat().st_size, 0, 12
    with open(path, "rb") as f:
        while offset + 16 <= size:
            f.seek(offset)
            kind, length = struct.unpack("<QQ", f.read(16))
            if kind == 0:
                break
            count, offset = count + 1, offset + 16 + length
    return count


def _view(sim, path: Path, a):
    import rerun as rr

    import railsim_node.viz.scene as scene
    from railsim_node.viz.rerun_sink import RerunSink
    if a.no_footer:
        file_sink = rr.FileSink
        scene.rr.FileSink = lambda p: file_sink(p, write_footer=False)
    sink = RerunSink.for_mode("save", sim, path=path, min_batch_frames=a.min_batch_frames)
    return sink.write, sink.close, lambda: _rrd_messages(path)


def _recording(sim, path: Path, a):
    from mcap.reader import make_reader

    from railsim_node.ros.messages import MessageBuilder, wire_messages
    from railsim_node.ros.topics import load_topic_map
    from railsim_node.sim import scenario_to_yaml
    from railsim_node.recording import Recorder
    builder = MessageBuilder(sim, load_topic_map())
    rec = Recorder(path, builder.topic_types(), builder.qos(), scenario_to_yaml(sim.scenario))

    def write(block):
        for topic, data, stamp in wire_messages(builder, block):
            rec.write_wire(topic, data, stamp)

    def chunks():
        with open(path, "rb") as f:
            return len(make_reader(f).get_summary().chunk_indexes)
    return write, rec.close, chunks


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("sink", choices=("view", "recording"))
    p.add_argument("--sim-s", type=float, default=10.0)
    p.add_argument("--chunk-steps", type=int, default=1500)
    p.add_argument("--min-batch-frames", type=int, default=20)
    p.add_argument("--no-footer", action="store_true")
    a = p.parse_args(argv)
    if not (a.sim_s > SETTLE_S + 2 and a.chunk_steps > 0 and a.min_batch_frames > 0):
        p.error(f"--sim-s > {SETTLE_S + 2:g}, --chunk-steps > 0 and --min-batch-frames > 0")
    sim = Simulation(load_scenario(None, ["solver.dt_s=1e-05", "solver.duration_s=0.0"]))
    with tempfile.TemporaryDirectory(prefix="railsim-sink-memory-") as tmp:
        path = Path(tmp) / ("view.rrd" if a.sink == "view" else "run.mcap")
        write, close, chunks = (_view if a.sink == "view" else _recording)(sim, path, a)
        samples, next_s = [], SETTLE_S
        while sim.time_s < a.sim_s:
            write(sim.step(a.chunk_steps))
            if sim.time_s >= next_s:
                samples.append((sim.time_s, _anon_mb()))
                next_s += 1.0
        close()
        t, mb = np.array(samples).T
        print(f"{a.sink}{'' if a.sink == 'recording' else f', batches of {a.min_batch_frames}'}"
              f"{', no footer' if a.no_footer else ''}: anonymous memory {mb[0]:.1f} -> {mb[-1]:.1f} MB from "
              f"{t[0]:.1f} to {t[-1]:.1f} s of sim time, {np.polyfit(t, mb, 1)[0]:+.4f} MB per simulated second; "
              f"{chunks() / sim.time_s:.0f} chunks per simulated second")
    return 0


if __name__ == "__main__":
    sys.exit(main())
