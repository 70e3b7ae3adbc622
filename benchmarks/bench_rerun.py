"""Cost of the rerun sink relative to the core, per simulated second.

    .venv/bin/python benchmarks/bench_rerun.py [--dt 1e-5] [--duration 0.1] [--chunk-steps 2000] [--field-rate 2000]

Runs the scenario once, timing `sim.step` (the core) and `RerunSink.write` + `close` (the scene,
streamed to an .rrd) separately; prints wall seconds per simulated second for each, their ratio,
frames logged and the file size. --chunk-steps mimics how the caller steps (the node steps in
small real-time chunks; `railsim simulate` in 20000-step chunks)."""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from railsim_node.sim import Simulation, load_scenario
from railsim_node.viz.rerun_sink import RerunSink


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=1e-5)
    ap.add_argument("--duration", type=float, default=0.1)
    ap.add_argument("--chunk-steps", type=int, default=2000)
    ap.add_argument("--field-rate", type=float, default=2000.0)
    ap.add_argument("--min-batch-frames", type=int, default=1)
    args = ap.parse_args()
    sc = load_scenario(None, [f"solver.dt_s={args.dt}", f"solver.duration_s={args.duration}",
                              f"output.field_rate_hz={args.field_rate}"])
    sim = Simulation(sc)
    sim.step(1)  # compile / warm up the kernel outside the timing
    sim.reset()
    total = int(round(args.duration / sim.dt_s))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.rrd"
        t0 = time.perf_counter()
        sink = RerunSink(path, sim, min_batch_frames=args.min_batch_frames)
        t_open = time.perf_counter() - t0
        t_sink = 0.0
        t_core = 0.0
        while sim.steps < total:
            t0 = time.perf_counter()
            block = sim.step(min(args.chunk_steps, total - sim.steps))
            t1 = time.perf_counter()
            sink.write(block)
            t2 = time.perf_counter()
            t_core += t1 - t0
            t_sink += t2 - t1
        t0 = time.perf_counter()
        sink.close()
        t_close = time.perf_counter() - t0
        size = path.stat().st_size
    sim_s = sim.time_s
    print(f"dt {sim.dt_s:g} s, {sim_s:.4f} s simulated, {total} steps in chunks of {args.chunk_steps}, "
          f"fields at {sim.field_rate_hz:g} Hz")
    print(f"  core      {t_core:8.3f} s wall = {t_core / sim_s:8.3f} s per simulated s")
    print(f"  rerun     {t_sink:8.3f} s wall = {t_sink / sim_s:8.3f} s per simulated s in write() "
          f"({sink.frames_logged} frames, {sink.scene.samples_logged} samples, {size / 1e6:.2f} MB)")
    print(f"            + once: {t_open:.3f} s to open (static geometry, blueprint), {t_close:.3f} s to close (flush)")
    print(f"  ratio     rerun write / core = {t_sink / t_core:.3f}; "
          f"including open+close = {(t_sink + t_open + t_close) / t_core:.3f}")


if __name__ == "__main__":
    main()
