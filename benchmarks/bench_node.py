"""What the ROS node costs over the bare core, on the same scenario (run by hand, not a test).

    .venv/bin/python benchmarks/bench_node.py [--duration 0.05] [--repeat 3] [--set KEY=VALUE ...]
                                              [--record] [--subscriber]

1. core:  Simulation.step() in chunks to the duration (nothing else), best of --repeat.
2. node:  railsim-node in a subprocess, real_time_factor 0 (as fast as possible), recording and
          3D view off (the view's cost: benchmarks/bench_rerun.py --node); its "real-time factor
          ... over the run" (sim time / wall time from the first chunk to done) and the same
          per CPU second of the node process (all threads), best of --repeat.
          --record adds runs with the MCAP recording on (benchmarks/bench_recording.py measures
          that overhead in detail); --subscriber runs with a second process subscribed to every topic.
3. where the node's time goes, per output sample, measured in this process: building the
   messages as wire bytes (MessageBuilder.serialized) and publishing them (rclpy, no subscriber).
Target (issue 3): node <= 15 % over the core at the default output rates. The CPU-time figures
hold on a loaded machine; the wall-time ones only on an idle one.
Runs alternate core / node so that load from other processes hits both alike.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
NODE_EXE = Path(sys.executable).with_name("railsim-node")
CHUNK_STEPS = 3000


def core_factor(overrides: list[str]) -> tuple[float, float]:
    """(sim s per wall s, sim s per CPU s) of Simulation.step() alone."""
    from railsim_node.sim import Simulation, load_scenario
    sim = Simulation(load_scenario(None, overrides))
    sim.step(100)
    sim.reset()
    total = int(round(sim.scenario.solver.duration_s / sim.dt_s))
    t0, c0 = time.perf_counter(), time.process_time()
    while sim.steps < total:
        sim.step(min(CHUNK_STEPS, total - sim.steps))
    return sim.time_s / (time.perf_counter() - t0), sim.time_s / (time.process_time() - c0)


def node_factor(overrides: list[str], env: dict, record: Path | None = None,
                subscriber: bool = False) -> tuple[float, float]:
    """(sim s per wall s, sim s per CPU s of the node process) over the node's run (from its log)."""
    args = [str(NODE_EXE), "--ros-args", "-p", "real_time_factor:=0.0", "-p", "rerun:=off", "-p",
            f"record_path:={record if record else chr(39) * 2}", "-p", f"scenario_set:={'; '.join(overrides)}"]
    sub = None
    if subscriber:
        sub = subprocess.Popen([sys.executable, str(REPO / "examples" / "ros_subscriber.py"), "--all", "--quiet"],
                               env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(2.0)
    try:
        out = subprocess.run(args, env=env, capture_output=True, text=True, timeout=3600)
    finally:
        if sub is not None:
            sub.terminate()
            sub.wait()
    m = re.search(r"real-time factor ([0-9.eE+-]+) over the run \(([0-9.eE+-]+) per CPU second\)", out.stdout + out.stderr)
    if out.returncode != 0 or not m:
        raise RuntimeError(f"railsim-node failed ({out.returncode}):\n{out.stdout}\n{out.stderr}")
    return float(m.group(1)), float(m.group(2))


def breakdown(overrides: list[str], domain: int) -> dict:
    import rclpy
    from railsim_node.ros.messages import MessageBuilder
    from railsim_node.recording.schemas import message_class
    from railsim_node.ros.topics import load_topic_map
    from railsim_node.sim import Simulation, load_scenario
    sim = Simulation(load_scenario(None, overrides))
    builder = MessageBuilder(sim, load_topic_map())
    sim.step(100)
    t0 = time.perf_counter()
    block = sim.step(20000)
    core = time.perf_counter() - t0
    builder.serialized(block)
    t0 = time.perf_counter()
    msgs = builder.serialized(block)  # what the node publishes: exact wire bytes, per-sample topics in bulk
    build = time.perf_counter() - t0
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("bench_pub", context=ctx)
    qos = builder.qos()
    pubs = {t: node.create_publisher(message_class(ty), t, qos[t]) for t, ty in builder.topic_types().items()}
    t0 = time.perf_counter()
    for topic, msg, _ in msgs:
        pubs[topic].publish(msg)
    publish = time.perf_counter() - t0
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    n = len(block)
    return {"samples": n, "messages": len(msgs), "core_us_per_sample": 1e6 * core / n,
            "build_us_per_sample": 1e6 * build / n, "publish_us_per_sample": 1e6 * publish / n,
            "build_us_per_message": 1e6 * build / len(msgs), "publish_us_per_message": 1e6 * publish / len(msgs)}


def summarise(runs: dict, base: str = "core") -> dict:
    """Best factor of each kind (wall: least disturbed run; CPU: robust to load) and the
    overheads over `base`: base factor / factor - 1 (the extra time per simulated second)."""
    out = {}
    for kind, values in runs.items():
        out[f"{kind}_factor_wall"] = max(w for w, _ in values)
        out[f"{kind}_factor_cpu"] = max(c for _, c in values)
    for kind in runs:
        if kind != base:
            for clock in ("wall", "cpu"):
                out[f"{kind}_overhead_{clock}_pct"] = 100 * (out[f"{base}_factor_{clock}"] / out[f"{kind}_factor_{clock}"] - 1)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=0.05, help="simulated seconds per run (default 0.05)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--record", action="store_true", help="also run the node with its MCAP recording on")
    ap.add_argument("--subscriber", action="store_true", help="also run with a subscriber process on every topic")
    ap.add_argument("--json", type=Path, help="write the figures here")
    a = ap.parse_args()
    overrides = [f"solver.duration_s={a.duration}"] + a.overrides
    domain = 91  # its own: not one the tests (1-89) or the other benchmarks use (tests/ros_common.py)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    runs = {"core": [], "node": []}
    for i in range(a.repeat):  # alternating, so that load from other processes hits both alike
        runs["core"].append(core_factor(overrides))
        runs["node"].append(node_factor(overrides, env))
        print(f"run {i + 1}: core {runs['core'][-1]}, node {runs['node'][-1]} (wall, CPU)", flush=True)
    if a.record:
        with tempfile.TemporaryDirectory() as d:
            runs["node_record"] = [node_factor(overrides, env, record=Path(d) / f"b{i}.mcap") for i in range(a.repeat)]
    if a.subscriber:
        runs["node_subscriber"] = [node_factor(overrides, env, subscriber=True) for _ in range(a.repeat)]
    res = {"scenario_overrides": overrides, "load_average_1min": os.getloadavg()[0], "runs": runs}
    res.update(summarise(runs))
    res["breakdown"] = breakdown(overrides, domain)
    print(json.dumps(res, indent=2))
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")
    ok = res["node_overhead_cpu_pct"] <= 15.0
    print(f"node costs {res['node_overhead_cpu_pct']:.1f} % CPU time ({res['node_overhead_wall_pct']:.1f} % wall time) "
          f"over the core (target <= 15 %): {'OK' if ok else 'OVER'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
