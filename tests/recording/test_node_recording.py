"""railsim-node's recording over real DDS: live == file == offline file == replay, the default
record_path, splitting, and SIGKILL of a recording node (loss within the flush bound, recover)."""

from __future__ import annotations

import re
import signal

import pytest
from recording_helpers import run_railsim, start_replay

from railsim_node.recording import Recording

NS = 1_000_000_000
SAMPLE_TOPIC = "/railsim/wheel_0/contact_force"
# 20 ms of sim time at dt 1e-5; samples at 2 kHz, whole-track fields at 500 Hz
NODE = {"dt_s": 1e-5, "duration_s": 0.02, "output_rate_hz": 2000.0, "field_rate_hz": 500.0,
        "real_time_factor": 0.0}
OFFLINE_SETS = ["solver.dt_s=1e-5", "solver.duration_s=0.02", "output.rate_hz=2000", "output.field_rate_hz=500"]
# /clock and /diagnostics are per chunk (the node's chunks depend on wall time), the rest per sample
PER_CHUNK = {"/clock", "/diagnostics"}


def _by_topic(rec: Recording) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    for m in rec.messages():
        out.setdefault(m.topic, []).append(m.data)
    return out


def _topic_types_qos():
    from railsim_node.ros.messages import MessageBuilder
    from railsim_node.ros.params import build_scenario
    from railsim_node.ros.topics import load_topic_map
    from railsim_node.sim import Simulation
    phys = {k: NODE[k] for k in ("dt_s", "duration_s", "output_rate_hz", "field_rate_hz")}
    b = MessageBuilder(Simulation(build_scenario("", "", phys)), load_topic_map())
    return b.topic_types(), b.qos()


def _received_equals_file(got: dict, in_file: dict, topics, startup=()) -> None:
    """Per topic: the same bytes in the same order. `startup`: topics whose first message (sent
    while the node starts, volatile) may go out before our reader has matched."""
    for topic in topics:
        received, held = [data for data, _ in got[topic]], in_file.get(topic, [])
        if topic in startup and len(held) == len(received) + 1:
            held = held[1:]
        assert len(received) == len(held), (topic, len(received), len(held))
        for i, (a, b) in enumerate(zip(received, held)):
            assert a == b, (topic, i, len(a), len(b), [k for k in range(min(len(a), len(b))) if a[k] != b[k]][:5])


def test_round_trip_live_file_offline_replay(ros, ros_env, node_processes, tmp_path):
    """What a live subscriber gets == what the node's file holds (bytes, order) == what `railsim
    simulate --mcap` writes offline (per-sample topics) == what `railsim replay` publishes."""
    types, qos = _topic_types_qos()
    got = ros.subscribe_raw(types, qos)
    path = tmp_path / "live.mcap"
    node = node_processes(dict(NODE, record_path=str(path), start_paused=True))
    assert ros.wait_for_publishers(list(types)), node.log()
    assert ros.handshake(), node.log()  # the reliable readers matched before the first sample
    from std_srvs.srv import Trigger
    assert ros.call(Trigger, "/railsim_node/resume").success
    assert node.wait(60) == 0, node.log()
    rec = Recording(path)
    assert rec.complete
    in_file = _by_topic(rec)
    reliable = [t for t in types if t != "/clock"]  # /clock is best effort, depth 1 (ROS convention)
    # The node waited for the acknowledgements before it exited: all is here, to be taken in
    startup = {"/diagnostics"}  # its first message may go out before the readers match
    ros.spin_until(lambda: all(len(got[t]) >= len(in_file.get(t, ())) - (t in startup) for t in reliable), 20)
    _received_equals_file(got, in_file, reliable, startup=startup)
    assert {d for d, _ in got["/clock"]} <= set(in_file["/clock"])
    stamps = [m.log_time for m in rec.messages([SAMPLE_TOPIC])]
    assert stamps == [k * NS // 2000 for k in range(1, 41)]  # no sample lost or repeated
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as reader:  # an independent reader decodes the node's file, /diagnostics too
        decoded = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages()]
    assert len(decoded) == rec.message_count

    offline = tmp_path / "offline.mcap"
    run_railsim("simulate", *[a for s in OFFLINE_SETS for a in ("--set", s)], "--mcap", offline)
    off = _by_topic(Recording(offline))
    assert set(off) == set(in_file) - {"/diagnostics"}  # the node alone reports diagnostics
    for topic in set(off) - PER_CHUNK:
        assert off[topic] == in_file[topic], topic

    replayed = ros.subscribe_raw({t: types[t] for t in reliable}, {t: qos[t] for t in reliable})
    for lst in replayed.values():
        lst.clear()
    proc = start_replay(ros, ros_env[1], path, reliable)
    total = sum(len(in_file.get(t, [])) for t in reliable)
    assert ros.spin_until(lambda: proc.poll() is not None and sum(map(len, replayed.values())) >= total, 60), \
        (proc.poll(), sum(map(len, replayed.values())), total)
    assert proc.returncode == 0, proc.stderr.read()
    _received_equals_file(replayed, in_file, reliable)


def test_default_record_path_is_timestamped_and_empty_is_off(node_processes, tmp_path):
    on, off = tmp_path / "on", tmp_path / "off"
    on.mkdir(), off.mkdir()
    short = dict(NODE, duration_s=0.002)
    a = node_processes(short, cwd=on)  # record_path left at its default
    b = node_processes(dict(short, record_path=""), cwd=off)
    assert a.wait(60) == 0, a.log()
    assert b.wait(60) == 0, b.log()
    files = list((on / "recordings").glob("*.mcap"))
    assert len(files) == 1 and re.fullmatch(r"paper_2014-\d{8}-\d{6}\.mcap", files[0].name), files
    rec = Recording(files[0])
    assert rec.complete and rec.scenario_yaml and rec.message_count > 0
    assert list(off.iterdir()) == [], list(off.iterdir())  # '' = no recording, nothing written


def test_node_splits_by_duration_and_selects_topics(node_processes, tmp_path):
    path = tmp_path / "split.mcap"
    node = node_processes(dict(NODE, record_path=str(path), record_split_duration_s=0.005,
                               record_topics=f"{SAMPLE_TOPIC},/clock"))
    assert node.wait(60) == 0, node.log()
    parts = sorted(tmp_path.glob("split_*.mcap"), key=lambda p: int(p.stem.split("_")[1]))
    assert len(parts) >= 4, parts  # 20 ms in 5 ms files
    stamps = []
    for p in parts:
        r = Recording(p)
        assert r.complete and r.scenario_yaml  # each part stands alone
        assert set(r.topics) == {SAMPLE_TOPIC, "/clock"}  # record_topics: only these
        first, last = r.time_range_ns
        assert last - first < 5_000_000 + NS // 2000, (p, first, last)
        stamps += [m.log_time for m in r.messages([SAMPLE_TOPIC])]
    assert stamps == [k * NS // 2000 for k in range(1, 41)]  # across the parts: all, once, in order


def test_sigkill_of_a_recording_node_then_recover(ros, node_processes, tmp_path):
    """Loss after SIGKILL <= record_flush_interval_s + one sample interval of sim time, counted
    from the newest sim time a subscriber saw; `railsim recover` completes the file."""
    from diagnostic_msgs.msg import DiagnosticArray
    flush_s = 0.005
    seen = []
    ros.node.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda m: seen.append(float({kv.key: kv.value for kv in m.status[0].values}["sim_time_s"])), 100)
    path = tmp_path / "killed.mcap"
    node = node_processes(dict(NODE, duration_s=0.0, record_path=str(path), record_flush_interval_s=flush_s))
    assert ros.spin_until(lambda: seen and seen[-1] > 0.03, 60), node.log()
    node.signal(signal.SIGKILL)
    node.wait(10)
    ros.spin_for(0.2)
    published_s = max(seen)
    rec = Recording(path)
    assert not rec.complete
    first, last = rec.time_range_ns
    lost_s = published_s - last / NS
    assert -1e-9 <= lost_s <= flush_s + 1 / NODE["output_rate_hz"] + 1e-9, (lost_s, published_s, last)
    stamps = [m.log_time for m in rec.messages([SAMPLE_TOPIC])]
    assert stamps == [k * NS // 2000 for k in range(1, len(stamps) + 1)]  # nothing missing before the cut
    n = rec.message_count
    p = run_railsim("recover", path)
    assert "recovered" in p.stdout, p.stdout
    fixed = Recording(path)
    assert fixed.complete and fixed.message_count == n and fixed.scenario_yaml == rec.scenario_yaml
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as r:
        assert r.message_count == n
