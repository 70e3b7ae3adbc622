"""railsim-node over real DDS: counts, stamps, /clock, services, parameters, signals."""

from __future__ import annotations

import signal
import time

import pytest
import yaml

from ros_common import reliable_reader
from ros_harness import FAST, STARTUP_TIMEOUT_S, builder_for

NS = 1_000_000_000
SAMPLE_TOPIC = "/railsim/wheel_0/contact_force"


def _stamp(msg) -> int:
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def _diag(msg) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


@pytest.fixture(scope="module")
def builder():
    return builder_for()


def _subscribe_all(probe, builder):
    probe.subscribe_map(builder.topic_types(), builder.qos())
    return builder.topic_types()


def test_every_sample_once_in_order_with_clock(probe, start_node, builder):
    types = _subscribe_all(probe, builder)
    node = start_node(start_paused=True)
    sample_topics = [t for t in types if t not in ("/clock", "/diagnostics", "/railsim/scenario",
                                                   "/railsim/markers", "/railsim/track/rail_profile",
                                                   "/railsim/track/sleeper_profile")]
    assert probe.wait_for_publishers(list(types)), node.log()
    assert probe.handshake(), node.log()  # the reliable readers matched
    assert probe.trigger("resume").success
    assert node.wait(60) == 0, node.log()
    got = probe.received
    n_expected = int(round(FAST["duration_s"] * FAST["output_rate_hz"]))  # 40
    n_fields = int(round(FAST["duration_s"] * FAST["field_rate_hz"]))  # 10
    # the node waited for the acknowledgements before it exited: all is here, to be taken in
    probe.spin_until(lambda: all(len(got.get(t, ())) >= n_expected for t in sample_topics) and all(
        len(got.get(t, ())) >= n_fields for t in ("/railsim/track/rail_profile", "/railsim/track/sleeper_profile"))
        and got.get("/diagnostics") and _diag(got["/diagnostics"][-1])["state"] == "done", 20)
    for topic in sample_topics:
        stamps = [_stamp(m) for m in got[topic]]
        assert len(stamps) == n_expected, (topic, len(stamps))
        # exactly the sample grid k / rate, k = 1..n: none lost, none repeated, in order
        assert stamps == [k * NS // int(FAST["output_rate_hz"]) for k in range(1, n_expected + 1)], topic
    for topic in ("/railsim/track/rail_profile", "/railsim/track/sleeper_profile"):
        stamps = [_stamp(m) for m in got[topic]]
        assert len(stamps) == n_fields and stamps == sorted(set(stamps)), (topic, stamps)
    cloud = got["/railsim/track/rail_profile"][-1]
    assert cloud.point_step == 24 and [f.name for f in cloud.fields] == ["x", "y", "z"]
    assert len(cloud.data) == 24 * cloud.width * cloud.height
    # the contact force is the static wheel load, up (z) and about 100 kN
    fz = [m.wrench.force.z for m in got[SAMPLE_TOPIC]]
    assert 80e3 < min(fz) and max(fz) < 120e3
    # /clock is monotonic and ends at the duration
    clock = [m.clock.sec * NS + m.clock.nanosec for m in got["/clock"]]
    assert clock and clock == sorted(clock) and clock[-1] == int(FAST["duration_s"] * NS)
    # the latched scenario is the one the node runs
    scen = yaml.safe_load(got["/railsim/scenario"][-1].data)
    assert scen["solver"]["dt_s"] == FAST["dt_s"] and scen["output"]["rate_hz"] == FAST["output_rate_hz"]
    diag = _diag(got["/diagnostics"][-1])
    assert diag["state"] == "done" and float(diag["sim_time_s"]) == pytest.approx(FAST["duration_s"])


@pytest.fixture
def past_a_stopped_reader(probe, start_node, ros_env):
    """start(**params) -> the node (start_paused, params), resumed once a reliable SAMPLE_TOPIC
    reader in another process was matched and then stopped with SIGSTOP: it acknowledges nothing.
    The reader is killed afterwards."""
    readers = []

    def start(**params):
        readers.append(reliable_reader(ros_env[1], SAMPLE_TOPIC, "/railsim_node", timeout_s=STARTUP_TIMEOUT_S))
        node = start_node(start_paused=True, **params)
        assert readers[-1].stdout.readline().strip() == "ready", node.log()
        readers[-1].send_signal(signal.SIGSTOP)
        assert probe.trigger("resume").success
        return node

    yield start
    for reader in readers:
        reader.kill()
        reader.wait()


def test_a_subscriber_slower_than_exit_ack_timeout_is_named_at_exit(past_a_stopped_reader):
    """At duration_s the node waits exit_ack_timeout_s for its reliable subscribers; one that has
    not acknowledged by then may miss the last messages, and the node says so, naming the topic,
    and still exits 0."""
    node = past_a_stopped_reader(exit_ack_timeout_s=1.0)
    assert node.wait(60) == 0, node.log()
    warnings = [ln for ln in node.log().splitlines() if "exit_ack_timeout_s = 1 s" in ln]
    assert len(warnings) == 1 and SAMPLE_TOPIC in warnings[0], node.log()


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_ends_the_wait_for_a_subscriber_that_acknowledges_nothing(probe, past_a_stopped_reader, stop):
    """exit_ack_timeout_s may be an hour: a signal while the node waits that long ends the wait,
    and the node exits 0, naming the topic it had not heard back on."""
    node = past_a_stopped_reader(exit_ack_timeout_s=3600.0)
    assert probe.spin_until(lambda: "waiting up to 3600 s" in node.log(), 60), node.log()
    node.signal(stop)
    assert node.wait(60) == 0, node.log()
    stopped = [ln for ln in node.log().splitlines() if "stopped while" in ln]
    assert len(stopped) == 1 and SAMPLE_TOPIC in stopped[0], node.log()


def test_real_time_factor_is_followed(probe, start_node):
    from diagnostic_msgs.msg import DiagnosticArray
    seen = []  # (receive time, diagnostics)
    probe.node.create_subscription(DiagnosticArray, "/diagnostics",
                                   lambda m: seen.append((time.monotonic(), _diag(m))), 50)
    # a target this machine reaches with most of its time to spare, loaded or not: what is
    # tested is the pacing, not whether the host is fast enough
    rtf, duration = 0.01, 0.01
    node = start_node(start_paused=True, real_time_factor=rtf, duration_s=duration)
    assert probe.wait_for_publishers(["/diagnostics"]), node.log()
    assert probe.handshake(), node.log()
    t0 = time.monotonic()
    assert probe.trigger("resume").success
    assert probe.spin_until(lambda: seen and seen[-1][1]["state"] == "done", 30), node.log()
    wall = seen[-1][0] - t0
    assert node.wait(30) == 0, node.log()
    # 0.01 s of sim time at factor 0.01 is 1 s of wall time (+ up to one chunk period)
    assert 0.9 < wall < 1.25, (wall, node.log())
    achieved = float([d for _, d in seen if d["state"] == "running"][-1]["real_time_factor_achieved"])
    assert achieved == pytest.approx(rtf, rel=0.15), (achieved, node.log())
    assert "cannot keep up" not in node.log()


def test_behind_runs_at_best_rate_and_says_so_once(probe, start_node, builder):
    """A target the core cannot reach on any machine (a factor of 1000; it manages about 1 at
    dt 1e-5), held for as many chunks as the test waits for, not for a duration a fast machine
    runs through before the warning is due: every sample once, in order; one warning."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import WrenchStamped
    forces = probe.subscribe(SAMPLE_TOPIC, WrenchStamped, builder.qos()[SAMPLE_TOPIC])
    diags = probe.subscribe("/diagnostics", DiagnosticArray, builder.qos()["/diagnostics"])
    rate_hz = 200.0  # a chunk's burst stays far below the topics' depth (1000) on a much faster machine too
    node = start_node(real_time_factor=1000.0, duration_s=0.0, output_rate_hz=rate_hz, start_paused=True)
    assert probe.wait_for_publishers([SAMPLE_TOPIC, "/diagnostics"]), node.log()
    assert probe.handshake(), node.log()
    assert probe.trigger("resume").success
    assert probe.spin_until(lambda: "cannot keep up" in node.log(), 60), node.log()
    said_at = len(diags)

    def behind_since_said() -> int:
        return sum(1 for m in diags[said_at:] if m.status[0].level == DiagnosticStatus.WARN)
    assert probe.spin_until(lambda: behind_since_said() >= 10, 60), node.log()  # still behind, chunk after chunk
    assert probe.trigger("pause").success
    assert probe.spin_until(lambda: _diag(diags[-1])["state"] == "paused", 10), node.log()
    n = int(float(_diag(diags[-1])["sim_time_s"]) * rate_hz + 1e-6)  # the samples up to where it paused
    assert probe.spin_until(lambda: len(forces) >= n, 30), (len(forces), n)
    probe.spin_for(0.5)  # nothing more arrives
    assert node.log().count("cannot keep up") == 1, node.log()
    assert [_stamp(m) for m in forces] == [k * NS // int(rate_hz) for k in range(1, n + 1)]


def test_a_new_factor_counts_from_the_change(probe, start_node):
    """Flat out (factor 0), then a slow factor: it goes on at once at the new factor instead of
    waiting until the slow target catches up with the sim time the fast run reached."""
    from diagnostic_msgs.msg import DiagnosticArray
    seen = []
    probe.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: seen.append(_diag(m)), 100)
    node = start_node(real_time_factor=0.0, duration_s=0.0)
    # 0.1 s of sim time reached flat out: at a factor of 0.01, 10 s of wall time counted from the start
    assert probe.spin_until(lambda: seen and float(seen[-1]["sim_time_s"]) > 0.1, STARTUP_TIMEOUT_S), node.log()
    assert probe.set_parameters(real_time_factor=0.01)[0].successful
    changed = len(seen)
    assert probe.spin_until(lambda: len(seen) > changed and seen[-1]["real_time_factor_target"] == "0.01", 10)
    sim_at_change = float(seen[-1]["sim_time_s"])
    # two chunks at the new factor (0.2 s of wall time), well before those 10 s are over
    assert probe.spin_until(lambda: float(seen[-1]["sim_time_s"]) >= sim_at_change + 2 * 0.01 * 0.1 - 1e-12, 5), \
        (seen[-1], node.log())
    chunk = [float(d["chunk_sim_s"]) for d in seen[changed:] if d["real_time_factor_target"] == "0.01"]
    assert max(chunk) <= 2 * 0.01 * 0.1 + 1e-9, chunk


def test_stays_up_after_duration_when_asked(probe, start_node):
    from diagnostic_msgs.msg import DiagnosticArray
    seen = []
    probe.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: seen.append(_diag(m)), 50)
    node = start_node(duration_s=0.002, exit_on_done=False, start_paused=True)
    assert probe.wait_for_publishers(["/diagnostics"]), node.log()
    assert probe.handshake(), node.log()  # the reader matched before the (short) run
    assert probe.trigger("resume").success
    assert probe.spin_until(lambda: seen and seen[-1]["state"] == "done", 30), node.log()
    probe.spin_for(1.0)
    assert node.proc.poll() is None  # still up
    r = probe.trigger("resume")
    assert not r.success and "done" in r.message, r.message  # reset or a larger duration_s goes on
    node.signal(signal.SIGINT)
    assert node.wait(10) == 0, node.log()


def test_services_pause_step_resume_reset(probe, start_node, builder):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import PointCloud2  # noqa: F401
    clock = probe.subscribe("/clock", Clock, builder.qos()["/clock"])
    from geometry_msgs.msg import WrenchStamped
    forces = probe.subscribe(SAMPLE_TOPIC, WrenchStamped, builder.qos()[SAMPLE_TOPIC])
    from std_msgs.msg import String
    scen = probe.subscribe("/railsim/scenario", String, builder.qos()["/railsim/scenario"])
    rtf, period = 0.01, 0.1  # one chunk = 1 ms of sim time = 2 samples at 2 kHz
    node = start_node(start_paused=True, real_time_factor=rtf, chunk_period_s=period, duration_s=0.0)
    assert probe.wait_for_publishers([SAMPLE_TOPIC, "/clock"]), node.log()
    assert probe.handshake(), node.log()
    assert not probe.trigger("pause").success  # already paused
    r = probe.trigger("step")
    assert r.success, r.message
    assert probe.spin_until(lambda: len(forces) == 2, 5), len(forces)
    probe.spin_for(0.5)
    assert len(forces) == 2  # paused: nothing more
    assert probe.spin_until(lambda: clock and clock[-1].clock.nanosec == 1_000_000, 5)
    assert probe.trigger("resume").success
    assert not probe.trigger("step").success  # step only while paused
    assert probe.spin_until(lambda: len(forces) >= 10, 10), len(forces)
    assert probe.trigger("pause").success
    probe.spin_for(0.5)
    n = len(forces)
    probe.spin_for(0.5)
    assert len(forces) == n
    stamps = [_stamp(m) for m in forces]
    assert stamps == [k * NS // 2000 for k in range(1, n + 1)]
    n_scen = len(scen)
    r = probe.trigger("reset")
    assert r.success, r.message
    assert probe.spin_until(lambda: len(scen) > n_scen, 5)  # the scenario goes out again
    assert probe.spin_until(lambda: clock[-1].clock.sec == 0 and clock[-1].clock.nanosec == 0, 5)
    assert probe.trigger("step").success  # reset kept it paused
    assert probe.spin_until(lambda: len(forces) == n + 2, 5)
    assert _stamp(forces[-2]) == NS // 2000  # back at the first sample after t = 0


def test_runtime_parameter_changes(probe, start_node):
    from std_msgs.msg import String
    from rclpy.qos import DurabilityPolicy, QoSProfile
    scen = probe.subscribe("/railsim/scenario", String, QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    node = start_node(start_paused=True, duration_s=0.0)
    assert probe.wait_for_publishers(["/railsim/scenario"]), node.log()
    bad = probe.set_parameters(speed_kmh=600.0)[0]
    assert not bad.successful and "speed_kmh" in bad.reason and "500" in bad.reason, bad.reason
    bad = probe.set_parameters(speed_kmh=0.0)[0]  # inside rclpy's range, the core rejects it
    assert not bad.successful and "vehicle.speed_kmh" in bad.reason, bad.reason
    bad = probe.set_parameters(flats="[{length_m: 0.9}]")[0]
    assert not bad.successful and "length_m" in bad.reason, bad.reason
    bad = probe.set_parameters(flats="[{length_m: ")[0]
    assert not bad.successful and "flats" in bad.reason, bad.reason
    bad = probe.set_parameters(record_path="/tmp/x.mcap")[0]
    assert not bad.successful and "start-up" in bad.reason, bad.reason
    bad = probe.set_parameters(chunk_period_s=2.0)[0]
    assert not bad.successful and "chunk_period_s" in bad.reason, bad.reason
    assert all(r.successful for r in probe.set_parameters(chunk_period_s=0.05, real_time_factor=0.5))
    ok = probe.set_parameters(speed_kmh=80)[0]  # an integer is fine
    assert ok.successful, ok.reason
    assert probe.spin_until(lambda: scen, 5)
    assert yaml.safe_load(scen[-1].data)["vehicle"]["speed_kmh"] == 100.0  # applies at reset
    r = probe.trigger("reset")
    assert r.success and "rebuilt" in r.message, r.message
    assert probe.spin_until(lambda: yaml.safe_load(scen[-1].data)["vehicle"]["speed_kmh"] == 80.0, 10)
    assert node.proc.poll() is None  # never crashed


@pytest.mark.parametrize("key, value, words", [
    ("speed_kmh", -5.0, ["speed_kmh", "500"]),
    ("dt_s", 0.5, ["dt_s", "0.001"]),
    ("flats", "'[{length_m: 0.9}]'", ["flats", "length_m"]),
    ("output_rate_hz", 0.0, ["output_rate_hz", "1"]),
])
def test_bad_parameter_file_one_line_error(ros_env, tmp_path, key, value, words):
    f = tmp_path / "bad.yaml"
    f.write_text(f"railsim_node:\n  ros__parameters:\n    record_path: ''\n    {key}: {value}\n")
    _assert_one_line_error(["--params-file", str(f)], ros_env[1], words)


def _assert_one_line_error(ros_args: list[str], env: dict, words: list[str]) -> None:
    """railsim-node with these ROS arguments fails with one stderr line holding `words`."""
    import subprocess
    from ros_harness import NODE_EXE, REPO
    r = subprocess.run([str(NODE_EXE), "--ros-args", *ros_args], env=env, cwd=REPO,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("railsim-node: error:"), r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_cleanly_and_closes_recording(probe, start_node, tmp_path, sig):
    from rosgraph_msgs.msg import Clock
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    clock = probe.subscribe("/clock", Clock, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    rec = tmp_path / "run.mcap"
    node = start_node(duration_s=0.0, real_time_factor=0.0, record_path=str(rec))
    assert probe.spin_until(lambda: clock and clock[-1].clock.nanosec > 5_000_000, STARTUP_TIMEOUT_S), node.log()
    node.signal(sig)
    t0 = time.monotonic()
    assert node.wait(10) == 0, node.log()
    assert time.monotonic() - t0 < 1.0, node.log()
    try:
        from railsim_node.recording.reader import open_recording
    except ImportError:
        pytest.skip("railsim_node.recording not available")
    r = open_recording(rec)  # a complete file: summary present
    counts = {}
    for m in r.messages():
        counts[m.topic] = counts.get(m.topic, 0) + 1
    assert counts.get(SAMPLE_TOPIC, 0) > 10 and counts.get("/railsim/scenario") == 1


def test_no_burst_after_a_stall(probe, start_node):
    """SIGSTOP the node for 1.5 s: afterwards it neither catches the missed sim time up in a burst
    nor drifts; chunks stay within two chunk periods of sim time."""
    from diagnostic_msgs.msg import DiagnosticArray
    seen = []
    probe.node.create_subscription(DiagnosticArray, "/diagnostics",
                                   lambda m: seen.append((time.monotonic(), _diag(m))), 100)
    rtf, period = 0.02, 0.1
    node = start_node(real_time_factor=rtf, chunk_period_s=period, duration_s=0.0)
    assert probe.spin_until(lambda: len(seen) > 8, STARTUP_TIMEOUT_S), node.log()
    node.signal(signal.SIGSTOP)
    probe.spin_for(1.5)
    sim_before = float(seen[-1][1]["sim_time_s"])
    n_before = len(seen)
    node.signal(signal.SIGCONT)
    t_cont = time.monotonic()
    probe.spin_for(1.0)
    after = [(t, d) for t, d in seen[n_before:] if d["state"] == "running"]
    assert len(after) >= 5, after
    chunk = [float(d["chunk_sim_s"]) for _, d in after]
    assert max(chunk) <= 2 * rtf * period + 1e-9, chunk  # no burst
    advanced = float(after[-1][1]["sim_time_s"]) - sim_before
    wall = after[-1][0] - t_cont
    # the 1.5 s stall is not made up: sim time grows by rtf x (wall since SIGCONT), give or take a chunk
    assert advanced < rtf * (wall + 2 * period), (advanced, wall)
    assert advanced > rtf * (wall - 2 * period), (advanced, wall)
    assert "cannot keep up" not in node.log()


def test_reset_while_recording_starts_a_new_file(probe, start_node, tmp_path):
    pytest.importorskip("railsim_node.recording.reader")
    from railsim_node.recording.reader import open_recording
    rec = tmp_path / "run.mcap"
    node = start_node(start_paused=True, duration_s=0.0, real_time_factor=0.01, record_path=str(rec))
    for name in ("step", "step", "reset", "step"):
        r = probe.trigger(name)
        assert r.success, (name, r.message, node.log())
    node.signal(signal.SIGINT)
    assert node.wait(10) == 0, node.log()
    first, second = open_recording(rec), open_recording(tmp_path / "run_reset1.mcap")
    for r, n_samples in ((first, 4), (second, 2)):  # 1 ms chunks at 2 kHz: 2 samples per step
        stamps = [m.log_time for m in r.messages() if m.topic == SAMPLE_TOPIC]
        assert stamps == [k * NS // 2000 for k in range(1, n_samples + 1)], stamps
        assert sum(1 for m in r.messages() if m.topic == "/railsim/scenario") == 1


@pytest.mark.parametrize("key, value, words", [
    ("record_compression", "bz2", ["record_compression", "zstd"]),
    ("record_topics", "/railsim/nope", ["record_topics", "/railsim/nope"]),
    ("record_path", "/proc/railsim/x.mcap", ["record_path", "/proc/railsim"]),
])
def test_bad_recording_parameter_one_line_error(ros_env, tmp_path, key, value, words):
    params = dict(FAST, record_path=str(tmp_path / "r.mcap"))
    params[key] = value
    _assert_one_line_error([a for k, v in params.items() for a in ("-p", f"{k}:={v}")], ros_env[1], words)
    assert not (tmp_path / "r.mcap").exists()


def test_each_reset_writes_its_own_recording_and_view(probe, start_node, tmp_path):
    """The .rrd is treated like the recording: every run (start, each reset, with or without a
    rebuild) gets its own pair of files, named alike, each with its own time axis from 0. Before,
    the view kept one .rrd: five resets put six runs on one time axis."""
    from railsim_node.recording.reader import open_recording
    from railsim_node.viz.rrd import rrd_time_range
    rec = tmp_path / "run.mcap"
    (tmp_path / "run_reset1.rrd").write_bytes(b"left from an earlier node: not to be replaced")
    node = start_node(start_paused=True, duration_s=0.0, real_time_factor=0.01, record_path=str(rec),
                      rerun="save")
    steps = {"run": 3, "run_reset2": 1, "run_reset3": 2}  # run_reset1 taken: the reset skips to 2
    for i, (name, n) in enumerate(steps.items()):
        if i:
            if i == 2:  # the second reset rebuilds the simulation
                assert all(r.successful for r in probe.set_parameters(speed_kmh=90.0))
            r = probe.trigger("reset")
            assert r.success and f"{name}.mcap" in r.message and f"{name}.rrd" in r.message, r.message
        for _ in range(n):
            assert probe.trigger("step").success, node.log()
    node.signal(signal.SIGINT)
    assert node.wait(10) == 0, node.log()
    assert (tmp_path / "run_reset1.rrd").read_bytes().startswith(b"left from")
    assert not (tmp_path / "run_reset1.mcap").exists()
    for name, n in steps.items():  # 1 ms chunks at 2 kHz: 2 samples per step
        stamps = [m.log_time for m in open_recording(tmp_path / f"{name}.mcap").messages()
                  if m.topic == SAMPLE_TOPIC]
        assert stamps == [k * NS // 2000 for k in range(1, 2 * n + 1)], (name, stamps)
        lo, hi = rrd_time_range(tmp_path / f"{name}.rrd")
        assert lo >= 0 and hi == pytest.approx(n * 1e-3, abs=1e-6), (name, lo, hi)
