"""What MCAP recording costs the node, and how large the files are (run by hand, not a test).

    .venv/bin/python benchmarks/bench_recording.py [--duration 0.05] [--repeat 3] [--set KEY=VALUE ...]

1. overhead: railsim-node (real_time_factor 0, as fast as possible) with record_path '' and with a
   recording, runs alternating so that load from other processes hits both alike; best of
   --repeat each, per wall second and per CPU second of the node process (the CPU figure holds
   on a loaded machine). Overhead = factor without / factor with - 1. Target (issue 4): <= 10 %.
2. components: the same cost measured in this process per CPU second (see `components`), the
   figure to trust on a loaded machine.
3. size: the recorded file per simulated second (default output rates: samples 10 kHz, fields
   2 kHz, markers 20 Hz), the CDR bytes per topic before compression, and the zstd ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_node import node_factor, summarise  # noqa: E402  (the same node runs)


def file_figures(path: Path, sim_s: float) -> dict:
    from railsim_node.recording import Recording
    rec = Recording(path)
    raw: dict[str, int] = {}
    for m in rec.messages():
        raw[m.topic] = raw.get(m.topic, 0) + len(m.data)
    size = path.stat().st_size
    total_raw = sum(raw.values())
    return {"file_bytes": size, "sim_s": sim_s, "file_mb_per_sim_s": size / sim_s / 1e6,
            "cdr_mb_per_sim_s": total_raw / sim_s / 1e6, "compression_ratio": total_raw / size,
            "messages": rec.message_count,
            "cdr_mb_per_sim_s_by_topic": {t: round(n / sim_s / 1e6, 4) for t, n in sorted(raw.items(), key=lambda kv: -kv[1])}}


def components(overrides: list[str], domain: int, repeat: int, steps: int = 20000) -> dict:
    """CPU seconds per simulated second, in this process, of what the node does per chunk: the
    core's steps, MessageBuilder.serialized, publishing (no subscriber) and recording
    (Recorder.write_wire + closing the file: chunking, zstd, summary); medians of `repeat`
    blocks of `steps` steps. Robust to load, unlike the node runs' factors."""
    import statistics
    import time

    import rclpy
    from railsim_node.recording import Recorder
    from railsim_node.ros.messages import MessageBuilder, scenario_yaml
    from railsim_node.recording.schemas import message_class
    from railsim_node.ros.topics import load_topic_map
    from railsim_node.sim import Simulation, load_scenario
    sim = Simulation(load_scenario(None, overrides))
    builder = MessageBuilder(sim, load_topic_map())
    types, qos = builder.topic_types(), builder.qos()
    builder.serialized(sim.step(100))
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_recording", context=ctx)
    pubs = {t: node.create_publisher(message_class(ty), t, qos[t]) for t, ty in types.items()}
    rows = {"core": [], "serialize": [], "publish": [], "record": []}
    sim_s = steps * sim.dt_s
    with tempfile.TemporaryDirectory() as d:
        rec = Recorder(Path(d) / "c.mcap", types, qos, scenario_yaml(sim))  # one file, as in the node
        for _ in range(repeat):
            c0 = time.process_time()
            block = sim.step(steps)
            c1 = time.process_time()
            entries = builder.serialized(block)
            c2 = time.process_time()
            for topic, data, _ in entries:
                pubs[topic].publish(data)
            c3 = time.process_time()
            for topic, data, stamp in entries:
                rec.write_wire(topic, data, stamp)
            c4 = time.process_time()
            for key, cpu in zip(rows, (c1 - c0, c2 - c1, c3 - c2, c4 - c3)):
                rows[key].append(cpu / sim_s)
        c0 = time.process_time()
        rec.close()  # the last chunk, the summary: shared out over the blocks
        close_cpu = (time.process_time() - c0) / (repeat * sim_s)
    rows["record"] = [r + close_cpu for r in rows["record"]]
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    out = {f"{k}_cpu_s_per_sim_s": statistics.median(v) for k, v in rows.items()}
    node_cpu = sum(out[f"{k}_cpu_s_per_sim_s"] for k in ("core", "serialize", "publish"))
    out["recording_share_of_node_pct"] = 100 * out["record_cpu_s_per_sim_s"] / node_cpu
    out["messages_per_block"] = len(entries)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.05, help="simulated seconds per run (default 0.05)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", type=Path, help="write the figures here")
    a = ap.parse_args()
    overrides = [f"solver.duration_s={a.duration}"] + a.overrides
    domain = 92  # its own: not one the tests (1-89) or the other benchmarks use (tests/ros_common.py)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    runs = {"node": [], "node_record": []}
    with tempfile.TemporaryDirectory() as d:
        for i in range(a.repeat):
            runs["node"].append(node_factor(overrides, env))
            path = Path(d) / f"run{i}.mcap"
            runs["node_record"].append(node_factor(overrides, env, record=path))
            print(f"run {i + 1}: off {runs['node'][-1]}, recording {runs['node_record'][-1]} (wall, CPU)", flush=True)
        size = file_figures(path, a.duration)
    res = {"scenario_overrides": overrides, "load_average_1min": os.getloadavg()[0], "runs": runs}
    best = summarise(runs, base="node")
    res.update(best)
    res["recording_overhead_wall_pct"] = best["node_record_overhead_wall_pct"]
    res["recording_overhead_cpu_pct"] = best["node_record_overhead_cpu_pct"]
    pairs = [100 * (off[1] / on[1] - 1) for off, on in zip(runs["node"], runs["node_record"])]
    res["recording_overhead_cpu_pct_pairs"] = pairs  # run i without / run i with: the spread shows the noise
    res["recording_overhead_cpu_pct_median_of_pairs"] = sorted(pairs)[len(pairs) // 2]
    res["size"] = size
    res["components"] = components(overrides, domain, a.repeat)
    print(json.dumps(res, indent=2))
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")
    share = res["components"]["recording_share_of_node_pct"]
    print(f"recording costs the node {res['recording_overhead_cpu_pct']:.1f} % CPU time best of runs "
          f"({res['recording_overhead_wall_pct']:.1f} % wall time; median of pairs "
          f"{res['recording_overhead_cpu_pct_median_of_pairs']:.1f} %, pairs "
          f"{min(pairs):.0f}..{max(pairs):.0f} %), {share:.1f} % by components "
          f"(target <= 10 %): {'OK' if share <= 10.0 else 'OVER'}; "
          f"{size['file_mb_per_sim_s']:.2f} MB per simulated second ({size['compression_ratio']:.1f}x zstd)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
