"""The launch scripts as users run them (bash, the real node over DDS, their default parameter
file), on a short scenario: the node alone, node + MCAP + .rrd, and the replay of what it wrote."""

from __future__ import annotations

import subprocess
import time

from ros_common import REPO

from railsim_node.recording.reader import Recording

SHORT = ["-p", "dt_s:=1e-5", "-p", "duration_s:=0.02", "-p", "output_rate_hz:=2000.0",
         "-p", "field_rate_hz:=500.0", "-p", "real_time_factor:=0.0"]
CONTACT_FORCE = "/railsim/wheel_0/contact_force"


def _script(name: str, *args: str, env: dict, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(REPO / "launch_scripts" / name), *args], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def test_node_alone_then_with_recording_and_view_then_replayed(ros_env, tmp_path, probe):
    from geometry_msgs.msg import WrenchStamped
    from std_srvs.srv import Trigger
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    _, env = ros_env
    alone = _script("node.sh", *SHORT, "-p", "record_path:=''", "-p", "rerun:=off", env=env)
    assert alone.returncode == 0, alone.stdout + alone.stderr
    assert "done: 0.02" in alone.stdout + alone.stderr

    mcap = tmp_path / "run.mcap"
    rec = _script("node_record_rrd.sh", *SHORT, "-p", f"record_path:={mcap}", env=env)
    assert rec.returncode == 0, rec.stdout + rec.stderr
    assert mcap.exists() and mcap.with_suffix(".rrd").exists(), rec.stdout + rec.stderr
    recorded = [m for m in Recording(mcap).messages() if m.topic == CONTACT_FORCE]
    assert len(recorded) == round(0.02 * 2000.0)

    got = probe.subscribe(CONTACT_FORCE, WrenchStamped, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    # Started paused and resumed once the probe sees its publisher (the script's fixed 1 s delay
    # is too short for discovery on a busy machine): nothing is sent unheard.
    replay = subprocess.Popen(["bash", str(REPO / "launch_scripts" / "replay.sh"), str(mcap), "--rate", "0.5",
                               "--start-paused"],
                              env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert probe.spin_until(lambda: probe.node.count_publishers(CONTACT_FORCE) > 0, 60), replay.poll()
    probe.spin_for(1.0)
    assert probe.call(Trigger, "/railsim_replay/resume").success
    deadline = time.monotonic() + 120
    while replay.poll() is None and time.monotonic() < deadline:
        probe.executor.spin_once(timeout_sec=0.05)
    probe.spin_for(2.0)  # what is still in flight
    out = replay.communicate(timeout=10)[0]
    assert replay.returncode == 0, out
    assert len(got) == len(recorded), out
