"""Memory growth of one output sink per simulated second, in-process (no ROS, no node).

    .venv/bin/python benchmarks/sink_memory.py view [--min-batch-frames 20] [--no-footer] [--split-s 0] [--sim-s 10]
    .venv/bin/python benchmarks/sink_memory.py recording [--chunk-bytes 1048576] [--sim-s 10]

The core steps in --chunk-steps chunks (1500 at dt 1e-5: what the node runs per 0.1 s tick at a
real-time factor of 0.15) and feeds one sink: `view` the rerun .rrd (RerunSink, rerun=save),
`recording` the MCAP (Recorder, the node's topics and bytes). Printed: the process's anonymous
memory (RssAnon) from the second simulated second on and its slope per simulated second, and how
many chunks the file got per simulated second (.rrd messages, or MCAP chunks) and the growth per
chunk. Beside it, to tell the components apart: the Python heap (tracemalloc, numpy's buffers
included; --tracemalloc, it slows the run, and prints the source lines that grew most), glibc's
heap (mallinfo2: Python's large objects, rclpy, the C++ of Fast DDS) and the rest of the anonymous
memory (mimalloc: rerun's Rust side and pyarrow; Python's small-object arenas). --no-footer: the
.rrd without rerun's footer (`FileSink(write_footer=False)`), to tell the footer's share apart.
--split-s: a new .rrd every so many simulated seconds (`RerunSink.split`, what the node does when
its recording splits), to see what a split frees.
"""

from __future__ import annotations

import argparse
import ctypes
import struct
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from railsim_node.sim import Simulation, load_scenario

SETTLE_S = 2.0  # sim time before the slope is fitted (JIT, first allocations)
TOP_GROWTH_LINES = 6  # --tracemalloc: the source lines whose allocations grew most, printed


def _anon_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("RssAnon:")) * 1024 / 1e6


class _MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                     "fsmblks", "uordblks", "fordblks", "keepcost")]


def _glibc_mb() -> float:
    """What glibc's malloc holds from the system (its arenas and its mmapped blocks), MB."""
    mallinfo2 = ctypes.CDLL(None).mallinfo2
    mallinfo2.restype = _MallInfo2
    info = mallinfo2()
    return (info.arena + info.hblkhd) / 1e6


def heaps_mb() -> tuple[float, float, float]:
    """This process's anonymous memory, glibc's heap and the Python heap (nan unless tracemalloc
    traces), MB: the components of a growth (soak_node.py samples the node with it too)."""
    traced = tracemalloc.get_traced_memory()[0] / 1e6 if tracemalloc.is_tracing() else float("nan")
    return _anon_mb(), _glibc_mb(), traced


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
    files = [path]

    def write(block):
        if a.split_s > 0 and sim.time_s >= len(files) * a.split_s:  # as the node's split recording's view
            files.append(path.with_name(f"{path.stem}_{len(files)}{path.suffix}"))
            sink.split(files[-1])
        sink.write(block)
    return write, sink.close, lambda: sum(_rrd_messages(f) for f in files)


def _recording(sim, path: Path, a):
    from mcap.reader import make_reader

    from railsim_node.ros.messages import MessageBuilder, wire_messages
    from railsim_node.ros.topics import load_topic_map
    from railsim_node.sim import scenario_to_yaml
    from railsim_node.recording import Recorder
    builder = MessageBuilder(sim, load_topic_map())
    rec = Recorder(path, builder.topic_types(), builder.qos(), scenario_to_yaml(sim.scenario),
                   chunk_size=a.chunk_bytes)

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
    p.add_argument("--split-s", type=float, default=0.0, help="view: go on in a new .rrd every this many sim seconds")
    p.add_argument("--chunk-bytes", type=int, default=1 << 20, help="recording: the MCAP chunk size")
    p.add_argument("--tracemalloc", action="store_true", help="also trace the Python heap")
    a = p.parse_args(argv)
    if not (a.sim_s > SETTLE_S + 2 and a.chunk_steps > 0 and a.min_batch_frames > 0 and a.chunk_bytes > 0
            and 0 <= a.split_s < 1e9):
        p.error(f"--sim-s > {SETTLE_S + 2:g}, --chunk-steps > 0, --min-batch-frames > 0, --chunk-bytes > 0 and "
                f"--split-s >= 0")
    if a.tracemalloc:
        tracemalloc.start()
    sim = Simulation(load_scenario(None, ["solver.dt_s=1e-05", "solver.duration_s=0.0"]))
    with tempfile.TemporaryDirectory(prefix="railsim-sink-memory-") as tmp:
        path = Path(tmp) / ("view.rrd" if a.sink == "view" else "run.mcap")
        write, close, chunks = (_view if a.sink == "view" else _recording)(sim, path, a)
        samples, next_s, cpu_start_s, first_snapshot = [], SETTLE_S, None, None
        while sim.time_s < a.sim_s:
            write(sim.step(a.chunk_steps))
            if sim.time_s >= next_s:
                if a.tracemalloc and first_snapshot is None:  # before the sample: it costs memory
                    first_snapshot = tracemalloc.take_snapshot()
                samples.append((sim.time_s, *heaps_mb()))
                cpu_start_s = time.process_time() if cpu_start_s is None else cpu_start_s
                next_s += 1.0
        cpu_per_s = (time.process_time() - cpu_start_s) / (sim.time_s - samples[0][0])
        growth = tracemalloc.take_snapshot().compare_to(first_snapshot, "lineno") if a.tracemalloc else []
        close()
        t, anon, glibc, traced = np.array(samples).T
        per_s = {name: np.polyfit(t, y, 1)[0] for name, y in
                 (("anon", anon), ("glibc", glibc), ("rest", anon - glibc), ("python", traced))}
        chunks_per_s = chunks() / sim.time_s
        label = (f"{a.sink}{f', {a.chunk_bytes} B chunks' if a.sink == 'recording' else f', batches of {a.min_batch_frames}'}"
                 f"{', no footer' if a.no_footer else ''}")
        print(f"{label}: anonymous memory {anon[0]:.1f} -> {anon[-1]:.1f} MB from {t[0]:.1f} to {t[-1]:.1f} s of "
              f"sim time, {per_s['anon']:+.4f} MB per simulated second; {chunks_per_s:.0f} chunks per simulated "
              f"second, {per_s['anon'] / chunks_per_s * 1e6:+.0f} B per chunk; {cpu_per_s:.2f} s of CPU per "
              f"simulated second")
        print(f"  of which per simulated second: glibc heap {per_s['glibc']:+.4f} MB, the rest (mimalloc, Python's small objects) "
              f"{per_s['rest']:+.4f} MB; Python heap (tracemalloc) {per_s['python']:+.4f} MB")
        for stat in growth[:TOP_GROWTH_LINES]:
            print(f"  grew {stat.size_diff / (t[-1] - t[0]) / 1e6:+.4f} MB per simulated second "
                  f"({stat.count_diff:+d} blocks): {stat.traceback[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
