"""Helpers of the recording / replay tests (conftest.py holds the fixtures).

Short runs: solver.dt_s=1e-5, duration <= 0.05 s."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from ros_common import REPO

BIN = Path(sys.executable).parent
RAILSIM = str(BIN / "railsim")
SHORT = ["solver.dt_s=1e-5", "solver.duration_s=0.05"]  # one marker snapshot (20 Hz) at 0.05 s


def run_railsim(*args, env=None, timeout=120, check=True) -> subprocess.CompletedProcess:
    p = subprocess.run([RAILSIM, *map(str, args)], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
    if check and p.returncode != 0:
        raise AssertionError(f"railsim {' '.join(map(str, args))} -> {p.returncode}\n{p.stdout}\n{p.stderr}")
    return p


def simulate_to(path: Path, *extra) -> Path:
    """`railsim simulate --mcap path` of the short run."""
    sets = [a for s in SHORT for a in ("--set", s)]
    run_railsim("simulate", *sets, *extra, "--mcap", path)
    return path


def synthetic_file(path: Path, n: int = 100, spacing_ns: int = 10_000_000, **recorder_options) -> Path:
    """A recording of n WrenchStamped (force.z = i) and n/10 Clock messages, spaced spacing_ns."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from railsim_node.recording import Recorder
    types = {"/f": "geometry_msgs/msg/WrenchStamped", "/clock": "rosgraph_msgs/msg/Clock"}
    qos = {"/f": QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
           "/clock": QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)}
    with Recorder(path, types, qos, "name: synthetic\n", **recorder_options) as rec:
        for i in range(n):
            t = i * spacing_ns
            m = WrenchStamped()
            m.header.stamp.sec, m.header.stamp.nanosec = t // 10**9, t % 10**9
            m.header.frame_id = "world"
            m.wrench.force.z = float(i)
            rec.write("/f", m, t)
            if i % 10 == 0:
                c = Clock()
                c.clock.sec, c.clock.nanosec = t // 10**9, t % 10**9
                rec.write("/clock", c, t)
    return path


def start_replay(ros, env: dict, path: Path, topics, *args) -> subprocess.Popen:
    """`railsim replay --start-paused path *args`, resumed once the probe `ros` sees its publishers
    on every topic (and a moment for the reliable readers to match): nothing is sent unheard."""
    from std_srvs.srv import Trigger
    proc = subprocess.Popen([RAILSIM, "replay", str(path), "--start-paused", "--quiet", *map(str, args)], cwd=REPO,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert ros.spin_until(lambda: all(ros.node.count_publishers(t) for t in topics), 30), proc.poll()
    ros.spin_for(1.0)
    assert ros.call(Trigger, "/railsim_replay/resume").success
    return proc
