"""Cost of the rerun 3D view relative to the core (and, with --node, to the ROS node).

    .venv/bin/python benchmarks/bench_rerun.py [--dt 1e-5] [--duration 0.2] [--chunk-steps 100]
        [--field-rate 2000] [--min-batch-frames 20] [--repeat 3] [--node]

In-process: the same run twice, the core alone and the core feeding `RerunSink` (an .rrd), stepped
in --chunk-steps chunks (the node steps in small chunks; `railsim simulate` in 20000-step ones).
It reports CPU seconds (median of --repeat runs): the core's (the main thread inside `sim.step`;
the kernel is single-threaded) and the view's (the rest of the process: `RerunSink` plus the
threads on which rerun encodes and writes), per simulated second, and their ratio. CPU time, not
wall time, so a loaded machine changes the figures little.

--node: railsim-node run twice in a subprocess (rerun=off, rerun=save, no MCAP recording,
real_time_factor 0 = as fast as it can), the real-time factor it reports at the end, and the CPU
time of the process. Wall-clock based: on a loaded machine repeat it."""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from railsim_node.sim import Simulation, load_scenario
from railsim_node.viz.rerun_sink import RerunSink


def _run_once(sc, chunk_steps: int, rrd: Path | None, min_batch: int) -> dict:
    """CPU seconds of the core (the main thread inside sim.step: the kernel is single-threaded)
    and of everything else in the process (RerunSink on the main thread plus rerun's own threads)."""
    sim = Simulation(sc)
    sim.step(1)  # compile / load the kernel outside the timing
    sim.reset()
    total = int(round(sc.solver.duration_s / sim.dt_s))
    cpu0, wall0, core = time.process_time(), time.perf_counter(), 0.0
    sink = RerunSink(rrd, sim, min_batch_frames=min_batch) if rrd else None
    while sim.steps < total:
        t0 = time.thread_time()
        block = sim.step(min(chunk_steps, total - sim.steps))
        core += time.thread_time() - t0
        if sink:
            sink.write(block)
    if sink:
        sink.close()
    cpu = time.process_time() - cpu0
    out = {"core_s": core, "rest_s": cpu - core, "wall_s": time.perf_counter() - wall0, "sim_s": sim.time_s}
    if sink:
        out.update(frames=sink.frames_logged, samples=sink.scene.samples_logged, mb=rrd.stat().st_size / 1e6)
    return out


def in_process(args) -> None:
    import statistics

    sc = load_scenario(None, [f"solver.dt_s={args.dt}", f"solver.duration_s={args.duration}",
                              f"output.field_rate_hz={args.field_rate}"])
    with tempfile.TemporaryDirectory() as tmp:
        alone = [_run_once(sc, args.chunk_steps, None, 1) for _ in range(args.repeat)]
        view = [_run_once(sc, args.chunk_steps, Path(tmp) / f"b{i}.rrd", args.min_batch_frames)
                for i in range(args.repeat)]
    med = lambda runs, key: statistics.median(r[key] for r in runs)  # noqa: E731
    sim_s = alone[0]["sim_s"]
    core_alone, core_with, rest = med(alone, "core_s"), med(view, "core_s"), med(view, "rest_s")
    print(f"dt {args.dt:g} s, {sim_s:.4f} s simulated in chunks of {args.chunk_steps} steps, fields at "
          f"{args.field_rate:g} Hz, sink batches of {args.min_batch_frames} snapshots; median of {args.repeat}")
    print(f"  core alone        {core_alone:7.3f} CPU s = {core_alone / sim_s:7.3f} per simulated s "
          f"(rest of the process {med(alone, 'rest_s'):.3f} s)")
    print(f"  core beside view  {core_with:7.3f} CPU s = {core_with / sim_s:7.3f} per simulated s")
    print(f"  the view          {rest:7.3f} CPU s = {rest / sim_s:7.3f} per simulated s "
          f"(RerunSink + rerun's threads; {view[0]['frames']} frames, {view[0]['samples']} samples, "
          f"{view[0]['mb']:.2f} MB = {view[0]['mb'] / sim_s:.1f} MB per simulated s)")
    print(f"  ratio             view / core = {rest / core_alone:.3f}")


def _node_once(rerun: str, args, tmp: Path) -> tuple[float, float]:
    node = Path(sys.executable).with_name("railsim-node")
    # its own domain: not one the tests (1-89) or the other benchmarks use (tests/ros_common.py)
    env = dict(os.environ, ROS_DOMAIN_ID="93", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    # quoted: ROS reads a bare off as the boolean false
    params = {"dt_s": args.dt, "duration_s": args.duration, "field_rate_hz": args.field_rate,
              "record_path": "''", "real_time_factor": 0.0, "rerun": f"'{rerun}'", "rerun_path": str(tmp / "node.rrd")}
    cmd = [str(node), "--ros-args"] + [a for k, v in params.items() for a in ("-p", f"{k}:={v}")]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(cmd, env=env, cwd=tmp, capture_output=True, text=True, timeout=3600)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    text = out.stdout + out.stderr
    m = re.search(r"real-time factor ([0-9.eE+-]+) over the run", text)
    if out.returncode != 0 or not m:
        raise SystemExit(f"railsim-node rerun={rerun} failed ({out.returncode}):\n{text[-2000:]}")
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return float(m.group(1)), cpu


def node(args) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        runs = {mode: [_node_once(mode, args, Path(tmp)) for _ in range(args.repeat)] for mode in ("off", "save")}
    print(f"railsim-node, {args.duration:g} s at dt {args.dt:g} s, fields {args.field_rate:g} Hz, "
          f"real_time_factor 0, no MCAP; best of {args.repeat}")
    best = {}
    for mode, rs in runs.items():
        rtf, cpu = max(r[0] for r in rs), min(r[1] for r in rs)
        best[mode] = (rtf, cpu)
        print(f"  rerun={mode:<5} real-time factor {rtf:.4f}  process CPU {cpu:.2f} s (start-up included)")
    print(f"  rerun=save / off: real-time factor x{best['save'][0] / best['off'][0]:.3f}, "
          f"CPU +{best['save'][1] - best['off'][1]:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=1e-5)
    ap.add_argument("--duration", type=float, default=0.2)
    ap.add_argument("--chunk-steps", type=int, default=100)
    ap.add_argument("--field-rate", type=float, default=2000.0)
    ap.add_argument("--min-batch-frames", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--node", action="store_true", help="also measure railsim-node with rerun=off and rerun=save")
    args = ap.parse_args()
    in_process(args)
    if args.node:
        node(args)


if __name__ == "__main__":
    main()
