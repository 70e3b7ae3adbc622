"""What MCAP recording costs the node, and how large the files are (run by hand, not a test).

    .venv/bin/python benchmarks/bench_recording.py [--duration 0.05] [--repeat 3] [--set KEY=VALUE ...]

1. overhead: railsim-node (real_time_factor 0, as fast as possible) with record_path '' and with a
   recording, runs alternating so that load from other processes hits both alike; best of
   --repeat each, per wall second and per CPU second of the node process (the CPU figure holds
   on a loaded machine). Overhead = factor without / factor with - 1. Target (issue 4): <= 10 %.
2. size: the recorded file per simulated second (default output rates: samples 10 kHz, fields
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.05, help="simulated seconds per run (default 0.05)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--json", type=Path, help="write the figures here")
    a = ap.parse_args()
    overrides = [f"solver.duration_s={a.duration}"] + a.overrides
    domain = 80 + os.getpid() % 10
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
    res["size"] = size
    print(json.dumps(res, indent=2))
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")
    ok = res["recording_overhead_cpu_pct"] <= 10.0
    print(f"recording costs the node {res['recording_overhead_cpu_pct']:.1f} % CPU time "
          f"({res['recording_overhead_wall_pct']:.1f} % wall time; target <= 10 %): {'OK' if ok else 'OVER'}; "
          f"{size['file_mb_per_sim_s']:.2f} MB per simulated second ({size['compression_ratio']:.1f}x zstd)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
