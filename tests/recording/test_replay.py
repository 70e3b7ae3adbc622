"""`railsim replay`: content and order through DDS, timing by log_time, selection, control, other
writers' files, and clear errors for bad files."""

from __future__ import annotations

import subprocess
import threading
import time

import numpy as np
import pytest
from recording_helpers import (FLOAT_S, RAILSIM, REPO, SPIN_S, ReplayControl, SteppedClock, run_railsim,
                               start_replay, synthetic_file)

from railsim_node.recording import Recording
from railsim_node.recording.player import Player, PlayOptions, open_recordings

# Timing is checked on a clock the test drives (SteppedClock), so it holds on a loaded machine as on
# a fast one. Every message is then published at its due time anchor + (log_time - start) / rate,
# never before it and at most one turn of the busy wait (SPIN_S) after; a player held up for HOLD_S
# (a descheduled process) publishes what fell due meanwhile at once, in order, and the next message
# on time again.
HOLD_S = 0.0255  # off the messages' 1 ms grid, so each is clearly before or after the hold's end
HELD_AFTER = 40  # published messages before the hold


def _play(ros, paths, clock=None, on_publish=None, **opts):
    """Run a Player in this process; [(RawMessage, wall time)] in publish order."""
    published = []

    def record(m, t):
        published.append((m, t))
        if on_publish is not None:
            on_publish(len(published))
    player = Player(open_recordings(paths), ros.node, PlayOptions(**opts), on_publish=record, clock=clock)
    stats = player.run()
    return published, stats, player


@pytest.mark.parametrize("rate", [1.0, 10.0])
def test_timing_follows_log_time(ros, tmp_path, rate):
    path = synthetic_file(tmp_path / "t.mcap", n=100, spacing_ns=10_000_000)  # 1 s, 110 messages
    clock = SteppedClock()

    def hold(count: int) -> None:
        if count == HELD_AFTER:
            clock.t += HOLD_S
    published, stats, _ = _play(ros, [path], clock=clock, on_publish=hold, rate=rate)
    assert len(published) == 110
    log = np.array([m.log_time for m, _ in published]) / 1e9
    assert np.all(np.diff(log) >= 0)  # in log_time order, nothing dropped (the count above)
    wall = np.array([t for _, t in published])
    err = wall - (wall[0] + (log - log[0]) / rate)  # the first message is due at the anchor
    resumed_s = wall[HELD_AFTER - 1] + HOLD_S
    late = np.flatnonzero(err > SPIN_S + FLOAT_S)
    assert err.min() > -FLOAT_S, err.min()  # never early
    # Late: exactly the messages that fell due during the hold, all published when it ended.
    assert list(late) == [i for i in range(HELD_AFTER, 110) if wall[0] + (log[i] - log[0]) / rate < resumed_s]
    assert len(late) >= 1 and np.allclose(wall[late], resumed_s, rtol=0, atol=FLOAT_S)
    assert stats.max_late_s == pytest.approx(err.max(), abs=FLOAT_S)
    assert abs((wall[-1] - wall[0]) - (log[-1] - log[0]) / rate) <= SPIN_S + FLOAT_S


def test_wall_clock_never_early(ros, tmp_path):
    """The real clock: no message goes out before its due time, however loaded the machine (it
    can only be late)."""
    path = synthetic_file(tmp_path / "w.mcap", n=100, spacing_ns=1_000_000)  # 0.1 s
    before = time.perf_counter()  # the schedule's anchor is later than this
    published, _, _ = _play(ros, [path], rate=2.0)
    log = np.array([m.log_time for m, _ in published]) / 1e9
    wall = np.array([t for _, t in published])
    assert len(published) == 110 and np.all(wall >= before + (log - log[0]) / 2.0)


def test_selection_offset_duration_loop(ros, tmp_path):
    path = synthetic_file(tmp_path / "s.mcap", n=100, spacing_ns=1_000_000)  # 0.1 s
    pub, _, _ = _play(ros, [path], rate=50.0, topics=["/f"])
    assert {m.topic for m, _ in pub} == {"/f"} and len(pub) == 100
    pub, _, _ = _play(ros, [path], rate=50.0, exclude_topics=["/f"])
    assert {m.topic for m, _ in pub} == {"/clock"} and len(pub) == 10
    pub, _, _ = _play(ros, [path], rate=50.0, topics=["/f"], start_offset_s=0.05, playback_duration_s=0.02)
    assert [m.log_time for m, _ in pub] == list(range(50_000_000, 70_000_001, 1_000_000))
    # loop: stopped after a few rounds (on a clock the test drives: no waiting, no polling)
    done = []

    def record(m, _t):
        done.append(m.log_time)
        if len(done) == 350:
            player.stop()
    player = Player([Recording(path)], ros.node, PlayOptions(rate=100.0, topics=["/f"], loop=True),
                    on_publish=record, clock=SteppedClock())
    stats = player.run()
    assert len(done) == 350 and stats.loops == 3  # nothing published after the stop
    assert done[:100] == done[100:200] == done[200:300] == sorted(done[:100]) == done[300:] + done[50:100]


def _paused_player(ros, tmp_path):
    """A player started paused over 20 /f messages 1 ms apart, on a SteppedClock, running in a
    thread: (player, clock, the log times it published, the thread)."""
    path = synthetic_file(tmp_path / "p.mcap", n=20, spacing_ns=1_000_000)
    got = []
    clock = SteppedClock(pausable=True)
    player = Player([Recording(path)], ros.node, PlayOptions(start_paused=True, topics=["/f"]),
                    on_publish=lambda m, t: got.append(m.log_time), clock=clock)
    th = threading.Thread(target=player.run)
    th.start()
    return player, clock, got, th


def test_pause_step_resume(ros, tmp_path):
    """Checked where the paused player waits with nothing to do (SteppedClock.until_idle), not
    after a fixed sleep: each step has published exactly one message by then."""
    player, clock, got, th = _paused_player(ros, tmp_path)
    try:
        assert clock.until_idle(1)
        assert got == []
        assert player.step() and clock.until_idle(2)
        assert got == [0]
        assert player.step() and clock.until_idle(3)
        assert got == [0, 1_000_000]
        assert player.resume()
        th.join(20)
        assert not th.is_alive()
    finally:
        player.stop()
        th.join(5)
    assert got == [i * 1_000_000 for i in range(20)]


def test_burst_right_after_a_seek_at_the_end(ros, tmp_path):
    """Paused at the end, a seek and at once a burst, before the playback thread has taken the
    seek (SteppedClock.hold_next_wake holds it): the burst plays from the new position, as when
    the thread is quicker (test_player_services met this race on one core)."""
    player, clock, got, th = _paused_player(ros, tmp_path)
    try:
        assert clock.until_idle(1) and player.burst(0) == 20 and clock.until_idle(2)  # paused at the end
        held, go_on = clock.hold_next_wake()
        assert player.seek(15_000_000) == 15_000_000
        assert held.wait(20)  # woken by the seek, not yet acting on it
        burst = []
        asking = threading.Thread(target=lambda: burst.append(player.burst(0)))
        asking.start()
        deadline = time.monotonic() + 20  # until the burst waits (or, wrongly, has returned)
        while asking.is_alive() and not player._burst_limit and time.monotonic() < deadline:
            time.sleep(0.001)
        go_on.set()
        asking.join(20)
        assert burst == [5] and got[20:] == [i * 1_000_000 for i in range(15, 20)], (burst, got[20:])
    finally:
        player.stop()
        th.join(5)


def _replay_proc(env, *args):
    return subprocess.Popen([RAILSIM, "replay", *map(str, args)], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_replay_publishes_the_file_bytes_in_order(ros, ros_env, offline_file):
    """What replay publishes (received raw through DDS) == what the file holds, per topic and in order."""
    rec = Recording(offline_file)
    types = {t: i.type_name for t, i in rec.topics.items() if t != "/clock"}
    got = ros.subscribe_raw(types, {t: i.qos_profiles[0] for t, i in rec.topics.items()})
    proc = start_replay(ros, ros_env[1], offline_file, types, "--rate", "0.2", "--exclude-topics", "/clock")
    expected = {t: [] for t in types}
    for m in rec.messages():
        if m.topic in expected:
            expected[m.topic].append(m.data)
    total = sum(map(len, expected.values()))
    assert ros.spin_until(lambda: sum(map(len, got.values())) >= total and proc.poll() is not None, 60), \
        (sum(map(len, got.values())), total, proc.poll())
    assert proc.returncode == 0, proc.stderr.read()
    for topic in types:
        received = [b for b, _ in got[topic]]
        assert len(received) == len(expected[topic]), topic
        for i, (a, b) in enumerate(zip(received, expected[topic])):
            assert a == b, (topic, i, len(a), len(b), [k for k in range(min(len(a), len(b))) if a[k] != b[k]][:10])


def test_replay_clock_and_services(ros, ros_env, tmp_path):
    from rosgraph_msgs.msg import Clock
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    path = synthetic_file(tmp_path / "c.mcap", n=200, spacing_ns=1_000_000)  # 0.2 s
    clocks, forces = [], []
    ros.node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    got = ros.subscribe_raw({"/f": "geometry_msgs/msg/WrenchStamped"})
    control = ReplayControl(ros)  # after the subscriptions: its handshake stands for their matching
    proc = _replay_proc(ros_env[1], path, "--clock", "100", "--start-paused", "--quiet")
    try:
        assert control.handshake(), proc.poll()
        assert ros.spin_until(lambda: len(clocks) >= 5, 20)  # /clock published while paused
        assert set(clocks) == {0}
        assert control.trigger("play_next").success
        assert ros.spin_until(lambda: len(got["/f"]) == 1, 10)
        assert control.trigger("resume").success
        assert ros.spin_until(lambda: proc.poll() is not None, 30)
        ros.spin_until(lambda: len(got["/f"]) == 200, 5)
        assert len(got["/f"]) == 200 and proc.returncode == 0
        assert max(clocks) > 100_000_000 and clocks == sorted(clocks)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_replays_a_file_written_by_rosbag2_tools(ros, tmp_path):
    """A file from another rosbag2 writer (rosbags' Writer, MCAP storage, version 9) plays back."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    String = store.types["std_msgs/msg/String"]
    Imu = store.types["sensor_msgs/msg/Imu"]
    bag = tmp_path / "bag"
    datas = []
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cs = w.add_connection("/chatter", String.__msgtype__, typestore=store)
        ci = w.add_connection("/imu", Imu.__msgtype__, typestore=store)
        for i in range(10):
            d = store.serialize_cdr(String(data=f"hello {i}"), String.__msgtype__)
            w.write(cs, i * 1_000_000, d)
            datas.append(("/chatter", i * 1_000_000, bytes(d)))
    for source in (bag, next(bag.glob("*.mcap"))):  # the bag directory (metadata.yaml) or its file
        pub, _, player = _play(ros, [source], rate=10.0)
        assert [(m.topic, m.log_time, m.data) for m, _ in pub] == datas
        assert player.topics["/imu"].type_name == "sensor_msgs/msg/Imu"  # declared, if never written


def test_bad_files_get_a_one_line_error(tmp_path, offline_file, ros_env):
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello\n")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(offline_file.read_bytes()[:3000])
    # unknown schema: a type no installed package defines
    from railsim_node.recording.writer import BagWriter
    unknown = tmp_path / "unknown.mcap"
    with BagWriter(unknown) as w:
        w.add_topic("/x", "acme_msgs/msg/Widget", definition="int32 a\n", type_hash="")
        w.write("/x", b"\x00\x01\x00\x00\x01\x00\x00\x00", 0)
    empty_dir = tmp_path / "empty_bag"
    empty_dir.mkdir()
    for path, needle in ((not_mcap, "not an MCAP file"), (cut, "truncated"), (unknown, "acme_msgs/msg/Widget"),
                         (tmp_path / "missing.mcap", "no such file"), (empty_dir, "no .mcap files")):
        p = run_railsim("replay", path, env=ros_env[1], check=False, timeout=60)
        assert p.returncode == 2, (path, p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and lines[0].startswith("railsim replay: error:"), p.stderr


def test_keys_in_a_terminal(ros, ros_env, tmp_path):
    """Space resumes and pauses, q quits (stdin a terminal: a pty). Each key waits for an event:
    the terminal in cbreak mode, a message received, the replay's answer line."""
    import os
    import pty
    import termios
    path = synthetic_file(tmp_path / "k.mcap", n=300, spacing_ns=10_000_000)  # 3 s
    got = ros.subscribe_raw({"/f": "geometry_msgs/msg/WrenchStamped"})
    control = ReplayControl(ros)  # after the subscription: its handshake stands for the matching
    master, slave = pty.openpty()
    proc = subprocess.Popen([RAILSIM, "replay", str(path), "--start-paused"], cwd=REPO, env=ros_env[1], stdin=slave,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    os.close(slave)
    try:
        assert "paused" in proc.stderr.readline()  # the start line
        assert control.handshake(), proc.poll()
        # Keys typed before the replay's key thread put the terminal in cbreak mode are discarded
        # (tty.setcbreak flushes pending input): wait for that mode (the termios of a pty's master
        # are its terminal's).
        deadline = time.monotonic() + 20
        while termios.tcgetattr(master)[3] & termios.ICANON and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not termios.tcgetattr(master)[3] & termios.ICANON, "the replay never read keys"
        os.write(master, b" ")
        assert proc.stderr.readline().strip() == "playing"
        assert ros.spin_until(lambda: len(got["/f"]) > 0, 20)
        os.write(master, b" ")
        assert proc.stderr.readline().strip() == "paused"
        os.write(master, b" ")
        assert proc.stderr.readline().strip() == "playing"
        os.write(master, b"q")
        assert proc.wait(10) == 0
        published = int(proc.stderr.read().split("published ")[1].split()[0])
        assert 0 < published < 330  # quit before the end
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        os.close(master)


def test_split_by_size_and_replay_of_the_parts(ros, tmp_path):
    limit = 20_000
    synthetic_file(tmp_path / "big.mcap", n=3000, spacing_ns=10_000_000, split_size_bytes=limit)
    parts = sorted(tmp_path.glob("big_*.mcap"), key=lambda p: int(p.stem.split("_")[1]))
    assert len(parts) >= 3, parts
    times = []
    for p in parts:
        r = Recording(p)
        assert r.complete and r.scenario_yaml == "name: synthetic\n"
        assert p.stat().st_size < 2 * limit, (p, p.stat().st_size)  # the limit, give or take a chunk
        times += [m.log_time for m in r.messages()]
    assert len(times) == 3300 and times == sorted(times)
    pub, _, _ = _play(ros, parts, rate=1000.0)  # parts given together play as one, in time order
    assert [m.log_time for m, _ in pub] == times


def test_from_recording_reproduces_the_run(tmp_path, offline_file):
    again = tmp_path / "again.mcap"
    run_railsim("simulate", "--from-recording", offline_file, "--mcap", again)
    a, b = Recording(offline_file), Recording(again)
    assert a.scenario_yaml == b.scenario_yaml
    assert [(m.topic, m.log_time, m.data) for m in a.messages()] == [(m.topic, m.log_time, m.data) for m in b.messages()]
