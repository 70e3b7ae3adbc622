"""`railsim replay` at parity with `ros2 bag play` (Jazzy): --remap, --regex / --exclude-regex,
--playback-until-sec / -nsec, --qos-profile-overrides-path, --wait-for-all-acked and the player
services set_rate, get_rate, is_paused, seek, burst, stop; each against subscribers in another
process (the replay runs as `railsim replay`, the probe or a subscriber script elsewhere), plus
the value checks of every numeric option.

Start handshake (no fixed sleep): the probe creates its subscriptions, then the replay starts
paused, then the probe calls ~/is_paused with a client created after the subscriptions. DDS
announces a participant's readers in order on one reliable channel, so once the replay has
answered (its reply writer matched the client's reply reader) it has also matched the readers
announced before it: nothing it publishes after that goes unheard."""

from __future__ import annotations

import signal
import subprocess
import time

import pytest
from ros_common import reliable_reader
from recording_helpers import FLOAT_S, RAILSIM, REPO, SPIN_S, ReplayControl, SteppedClock, synthetic_file

from railsim_node.cli import main as railsim_main
from railsim_node.recording import Recording
from railsim_node.recording.player import PlayOptions, Player, open_recordings, selected_topics
from railsim_node.recording.schemas import message_class

WRENCH = "geometry_msgs/msg/WrenchStamped"
STRING = "std_msgs/msg/String"


def _reliable(depth=10_000):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def _multi_topic_file(path, n=20):
    """/f (WrenchStamped), /a/x, /a/y, /b/z (String) and /clock, n messages each, 1 ms apart."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from geometry_msgs.msg import WrenchStamped
    from railsim_node.recording import Recorder
    names = ("/a/x", "/a/y", "/b/z")
    types = {"/f": WRENCH, **{t: STRING for t in names}, "/clock": "rosgraph_msgs/msg/Clock"}
    qos = {t: _reliable(1000) for t in types}
    qos["/clock"] = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    with Recorder(path, types, qos, "name: multi\n") as rec:
        for i in range(n):
            t = i * 1_000_000
            w = WrenchStamped()
            w.wrench.force.z = float(i)
            rec.write("/f", w, t)
            for name in names:
                rec.write(name, String(data=f"{name} {i}"), t)
            c = Clock()
            c.clock.nanosec = t
            rec.write("/clock", c, t)
    return path


def _file_bytes(path, topic):
    return [m.data for m in Recording(path).messages() if m.topic == topic]


def _start(ros, env, path, *args):
    """`railsim replay --start-paused path *args`, after the probe's subscriptions and clients
    exist; returns (process, _Control) once the handshake is done."""
    control = ReplayControl(ros)
    proc = subprocess.Popen([RAILSIM, "replay", str(path), "--start-paused", *map(str, args)], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if not control.handshake():
        proc.kill()
        raise AssertionError(f"replay did not come up: {proc.communicate()[1]}")
    return proc, control


def _finish(ros, proc, timeout=30.0):
    """Spin the probe until the replay exits; its stderr."""
    assert ros.spin_until(lambda: proc.poll() is not None, timeout), "replay still running"
    err = proc.stderr.read()
    assert proc.returncode == 0, err
    return err


@pytest.fixture
def replays():
    started = []
    yield started
    for p in started:
        if p.poll() is None:
            p.kill()
        p.wait()


# -- --remap ----------------------------------------------------------------------------------
def test_remap_renames_the_published_topic(ros, ros_env, tmp_path, replays):
    path = synthetic_file(tmp_path / "r.mcap", n=50, spacing_ns=1_000_000)
    got = ros.subscribe_raw({"/g": WRENCH, "/f": WRENCH})
    proc, ctl = _start(ros, ros_env[1], path, "-m", "/f:=/g", "--rate", "5")
    replays.append(proc)
    assert ros.wait_for_publishers(["/g"])
    assert ros.node.count_publishers("/f") == 0
    assert ctl.trigger("resume").success
    err = _finish(ros, proc)
    assert [b for b, _ in got["/g"]] == _file_bytes(path, "/f")
    assert got["/f"] == []
    assert "remapped /f -> /g" in err


# -- --topics / --regex / --exclude-topics / --exclude-regex ----------------------------------
@pytest.mark.parametrize("options, expected", [
    (dict(), {"/f", "/a/x", "/a/y", "/b/z", "/clock"}),
    (dict(regex="/a/.*"), {"/a/x", "/a/y"}),
    (dict(regex="/a"), set()),  # a full match, as std::regex_match
    (dict(topics=["/f"], regex="/a/.*"), {"/f", "/a/x", "/a/y"}),  # listed or matched
    (dict(topics=["/f", "/a/y"], exclude_regex="/a/.*"), {"/f"}),  # exclusion wins over --topics
    (dict(regex="/a/.*", exclude_topics=["/a/x"]), {"/a/y"}),
    (dict(exclude_regex="/a/.*|/clock"), {"/f", "/b/z"}),
    (dict(regex=".*", exclude_regex="/b/.*", exclude_topics=["/f"]), {"/a/x", "/a/y", "/clock"}),
])
def test_selection_follows_rosbag2(tmp_path, options, expected):
    path = _multi_topic_file(tmp_path / "m.mcap", n=2)
    assert set(selected_topics(open_recordings([path]), PlayOptions(**options))) == expected


@pytest.mark.parametrize("args, expected", [
    (("--topics", "/f", "-e", "/a/.*", "-x", "/a/y"), {"/f", "/a/x"}),
    (("--exclude-regex", "/a/.*", "--exclude-topics", "/clock", "--regex", "/[fb].*"), {"/f", "/b/z"}),
])
def test_regex_options_through_dds(ros, ros_env, tmp_path, replays, args, expected):
    path = _multi_topic_file(tmp_path / "m.mcap")
    topics = {"/f": WRENCH, "/a/x": STRING, "/a/y": STRING, "/b/z": STRING}
    got = ros.subscribe_raw(topics)
    proc, ctl = _start(ros, ros_env[1], path, "--rate", "5", *args)
    replays.append(proc)
    assert ros.spin_until(lambda: _replay_publishes(ros, set(topics)) == expected - {"/clock"}, 20), \
        _replay_publishes(ros, set(topics))
    assert ctl.trigger("resume").success
    _finish(ros, proc)
    for topic in topics:
        assert [b for b, _ in got[topic]] == (_file_bytes(path, topic) if topic in expected else []), topic


def _replay_publishes(ros, topics: set) -> set | None:
    """Which of `topics` the probe's graph lists as published by node railsim_replay; None while
    it does not know the node: it learns a node's name from the ros_discovery_info topic, on its
    own schedule, so a publisher can be in the graph before its node is (rclpy then raises
    NodeNameNonExistentError)."""
    from rclpy.node import NodeNameNonExistentError
    try:
        return topics & {t for t, _ in ros.node.get_publisher_names_and_types_by_node("railsim_replay", "/")}
    except NodeNameNonExistentError:
        return None


# -- --playback-until-sec / --playback-until-nsec (with --playback-duration) ------------------
@pytest.mark.parametrize("args, first_ms, last_ms", [
    (("--playback-until-sec", "0.0305"), 0, 30),
    (("--playback-until-nsec", "20000000", "--playback-duration", "0.05"), 0, 50),  # the later end wins
    (("--start-offset", "0.01", "--playback-duration", "0.01", "--playback-until-nsec", "40000000"), 10, 40),
])
def test_playback_until(ros, ros_env, tmp_path, replays, args, first_ms, last_ms):
    path = synthetic_file(tmp_path / "u.mcap", n=100, spacing_ns=1_000_000)
    got = ros.subscribe_raw({"/f": WRENCH})
    proc, ctl = _start(ros, ros_env[1], path, "--rate", "5", "--topics", "/f", *args)
    replays.append(proc)
    assert ctl.trigger("resume").success
    _finish(ros, proc)
    assert [b for b, _ in got["/f"]] == _file_bytes(path, "/f")[first_ms:last_ms + 1]


def test_end_time_is_the_later_of_duration_and_until(ros, tmp_path):
    """rosbag2 configure_play_until_timestamp: max(start + duration, until)."""
    path = synthetic_file(tmp_path / "e.mcap", n=10, spacing_ns=1_000_000)
    recs = open_recordings([path])
    end = lambda **o: Player(recs, ros.node, PlayOptions(**o)).end_ns  # noqa: E731
    assert end() is None
    assert end(playback_until_ns=3_000_000) == 3_000_000
    assert end(start_offset_s=0.002, playback_duration_s=0.004) == 6_000_000
    assert end(start_offset_s=0.002, playback_duration_s=0.004, playback_until_ns=3_000_000) == 6_000_000
    assert end(playback_duration_s=0.001, playback_until_ns=8_000_000) == 8_000_000


# -- --qos-profile-overrides-path --------------------------------------------------------------
def test_qos_override_replaces_the_recorded_profile(ros, ros_env, tmp_path, replays):
    """/f was recorded reliable and volatile; the override makes it transient-local with a depth
    of 100 and explicit durations: a reader that joins after the playback gets the history,
    which no writer with the recorded profile could give it (a transient-local reader does not
    even match a volatile writer), and the graph shows every overridden policy."""
    from rclpy.qos import DurabilityPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
    path = synthetic_file(tmp_path / "q.mcap", n=30, spacing_ns=1_000_000)
    overrides = tmp_path / "override.yaml"
    overrides.write_text("/f:\n  history: keep_last\n  depth: 100\n  reliability: reliable\n"
                         "  durability: transient_local\n  deadline: {sec: 2, nsec: 500}\n"
                         "  lifespan: {sec: 30, nsec: 0}\n  liveliness: automatic\n"
                         "  liveliness_lease_duration: {sec: 4, nsec: 0}\n")
    proc, ctl = _start(ros, ros_env[1], path, "--qos-profile-overrides-path", overrides, "--topics", "/f")
    replays.append(proc)
    assert ros.wait_for_publishers(["/f"])
    offered = ros.node.get_publishers_info_by_topic("/f")[0].qos_profile
    assert offered.reliability == ReliabilityPolicy.RELIABLE
    assert offered.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert offered.deadline.nanoseconds == 2_000_000_500
    assert offered.lifespan.nanoseconds == 30_000_000_000
    assert offered.liveliness == LivelinessPolicy.AUTOMATIC
    assert offered.liveliness_lease_duration.nanoseconds == 4_000_000_000
    assert ctl.set("burst", "num_messages", 0) == (True, "30")  # paused at the end: the process stays
    late_got: list = []
    ros.node.create_subscription(message_class(WRENCH), "/f", lambda m: late_got.append(m.wrench.force.z),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert ros.spin_until(lambda: len(late_got) == 30, 20), late_got
    assert late_got == [float(i) for i in range(30)]
    assert ctl.trigger("stop").success
    _finish(ros, proc)


# -- --wait-for-all-acked ----------------------------------------------------------------------
def _replay_with_a_stopped_reader(ros, env, tmp_path, replays, timeout_ms):
    """A paused replay of 50 /f messages with --wait-for-all-acked timeout_ms, the probe's reader
    and a reliable reader in another process, stopped (SIGSTOP) once the replay has matched it:
    it acknowledges nothing until SIGCONT. (probe's messages, reader process, replay process, _Control)"""
    path = synthetic_file(tmp_path / "w.mcap", n=50, spacing_ns=1_000_000)
    got = ros.subscribe_raw({"/f": WRENCH})
    sub = reliable_reader(env, "/f", "/railsim_replay", count=50)
    replays.append(sub)
    proc, ctl = _start(ros, env, path, "--topics", "/f", "--wait-for-all-acked", timeout_ms)
    replays.append(proc)
    assert sub.stdout.readline().strip() == "ready"
    sub.send_signal(signal.SIGSTOP)
    return got, sub, proc, ctl


def test_wait_for_all_acked_forever_even_after_stop(ros, ros_env, tmp_path, replays):
    """0 = no timeout, and (as rosbag2) also after a stop; railsim's default does not wait after a
    stop, so a replay still running 2 s after ~/stop is waiting for the stopped reader."""
    got, sub, proc, ctl = _replay_with_a_stopped_reader(ros, ros_env[1], tmp_path, replays, "0")
    assert ctl.set("burst", "num_messages", 0) == (True, "50")
    assert ros.spin_until(lambda: len(got["/f"]) == 50, 20)
    assert ctl.trigger("stop").success
    assert not ros.spin_until(lambda: proc.poll() is not None, 2.0)  # waiting, as long as it takes
    sub.send_signal(signal.SIGCONT)
    _finish(ros, proc)
    assert sub.wait(20) == 0 and sub.stdout.read().strip() == "50"


def test_wait_for_all_acked_timeout(ros, ros_env, tmp_path, replays):
    got, sub, proc, ctl = _replay_with_a_stopped_reader(ros, ros_env[1], tmp_path, replays, "800")
    assert ctl.trigger("resume").success
    assert ros.spin_until(lambda: len(got["/f"]) == 50, 20)
    done = time.monotonic()
    err = _finish(ros, proc)
    assert time.monotonic() - done > 0.7  # 800 ms from the last publish, which came before `done`
    assert "not acknowledged within 800 ms: /f" in err
    sub.send_signal(signal.SIGCONT)  # (the fixture ends it: the replay is gone, and its messages with it)


def test_sigterm_ends_a_wait_without_timeout(ros, ros_env, tmp_path, replays):
    got, _sub, proc, ctl = _replay_with_a_stopped_reader(ros, ros_env[1], tmp_path, replays, "0")
    assert ctl.trigger("resume").success
    assert ros.spin_until(lambda: len(got["/f"]) == 50, 20)
    assert ctl.trigger("is_paused").success is False and proc.poll() is None  # played; waiting for acks
    proc.send_signal(signal.SIGTERM)
    _finish(ros, proc, timeout=10)


# -- services: is_paused, get_rate / set_rate, burst, play_next, seek, stop -------------------
def test_player_services(ros, ros_env, tmp_path, replays):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    path = synthetic_file(tmp_path / "s.mcap", n=100, spacing_ns=1_000_000)  # /f at 0..99 ms
    data = _file_bytes(path, "/f")
    got = ros.subscribe_raw({"/f": WRENCH})
    proc, ctl = _start(ros, ros_env[1], path, "--topics", "/f", "--loop")
    replays.append(proc)
    received = lambda: [data.index(b) for b, _ in got["/f"]]  # noqa: E731  (the message numbers)

    assert ctl.rate() == 1.0
    assert ctl.set("set_rate", "rate", 0.5)[0] and ctl.rate() == 0.5
    assert ctl.set("set_rate", "rate", -1.0)[0] is False and ctl.rate() == 0.5  # rosbag2: rate > 0
    assert ctl.set("set_rate", "speed", 2.0)[0] is False

    assert ctl.set("burst", "num_messages", 5) == (True, "5")
    assert ros.spin_until(lambda: len(got["/f"]) == 5, 10) and received() == [0, 1, 2, 3, 4]
    assert ctl.trigger("play_next").success
    assert ros.spin_until(lambda: len(got["/f"]) == 6, 10) and received()[-1] == 5

    assert ctl.set("seek", "time_ns", 50_000_000) == (True, "50000000")
    assert ctl.set("burst", "num_messages", 3) == (True, "3")
    assert ros.spin_until(lambda: len(got["/f"]) == 9, 10) and received()[-3:] == [50, 51, 52]
    assert ctl.set("seek", "time_ns", -5) == (True, "0")  # clamped to the start
    assert ctl.trigger("play_next").success
    assert ros.spin_until(lambda: len(got["/f"]) == 10, 10) and received()[-1] == 0

    assert ctl.set("burst", "num_messages", 0) == (True, "99")  # 0: the rest of the recording
    assert ros.spin_until(lambda: len(got["/f"]) == 109, 10) and received()[-99:] == list(range(1, 100))
    assert ctl.trigger("is_paused").success and proc.poll() is None  # paused at the end, waiting
    assert ctl.trigger("play_next").success is False  # nothing left
    assert ctl.set("seek", "time_ns", 90_000_000)[0]
    assert ctl.set("burst", "num_messages", 0) == (True, "10")
    assert ros.spin_until(lambda: len(got["/f"]) == 119, 10) and received()[-10:] == list(range(90, 100))

    # The rate through the node parameter (`ros2 param set`), then one pass from the start: whole,
    # in order, and not sooner than 99 ms of recording take at rate 0.25 (the player is never early,
    # and perf_counter is the one monotonic clock of the machine, in both processes). How exactly
    # the rate spaces the messages is checked on a clock the test drives, in
    # test_rate_parameter_spaces_the_messages: a wall-clock span would depend on the machine's load.
    assert ctl.set("seek", "time_ns", 0)[0]
    ok = ctl.call("set_parameters", SetParameters.Request(
        parameters=[Parameter("rate", value=0.25).to_parameter_msg()])).results[0].successful
    assert ok and ctl.rate() == 0.25
    got["/f"].clear()
    resumed = time.perf_counter()
    assert ctl.trigger("resume").success and ctl.trigger("is_paused").success is False
    assert ros.spin_until(lambda: len(got["/f"]) >= 100, 20)
    first_pass = got["/f"][:100]
    assert [data.index(b) for b, _ in first_pass] == list(range(100))
    assert first_pass[-1][1] - resumed >= 0.099 / 0.25
    assert ctl.trigger("stop").success  # --loop: only stop ends it
    _finish(ros, proc)


def test_rate_parameter_spaces_the_messages(ros, tmp_path):
    """The replay's services and `rate` parameter (commands/replay.py) on a node in this process,
    its player on a clock the test drives (SteppedClock): the rate set through ~/set_parameters
    spaces one pass exactly, 1 ms of recording per 4 ms at rate 0.25, whatever the machine's load."""
    import threading

    import numpy as np
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    from railsim_node.commands import replay
    path = synthetic_file(tmp_path / "r.mcap", n=100, spacing_ns=1_000_000)  # /f at 0..99 ms
    node = ros.rclpy.create_node(replay.NODE_NAME, context=ros.ctx)
    published = []
    clock = SteppedClock(pausable=True)
    player = Player([Recording(path)], node, PlayOptions(topics=["/f"], start_paused=True),
                    on_publish=lambda m, t: published.append((m.log_time, t)), clock=clock)
    replay._declare_rate(node, player)
    replay._services(node, player)
    ros.executor.add_node(node)
    ctl = ReplayControl(ros)
    playing = threading.Thread(target=player.run)
    playing.start()
    try:
        assert ctl.handshake()
        ok = ctl.call("set_parameters", SetParameters.Request(
            parameters=[Parameter("rate", value=0.25).to_parameter_msg()])).results[0].successful
        assert ok and ctl.rate() == 0.25 and published == []  # paused: nothing yet
        assert ctl.trigger("resume").success
        assert ros.spin_until(lambda: not playing.is_alive(), 20)  # no --loop: the pass ends the run
    finally:
        player.stop()
        playing.join(10)
        ros.executor.remove_node(node)
        node.destroy_node()
    assert [log for log, _ in published] == [i * 1_000_000 for i in range(100)]
    wall = np.array([t for _, t in published])
    due = wall[0] + np.arange(100) * 0.004  # the first message is due at the resume
    assert np.all(wall >= due - FLOAT_S) and np.all(wall - due <= SPIN_S + FLOAT_S), (wall - due).max()


# -- bad values: one line naming the option and its range, exit 2 -----------------------------
@pytest.mark.parametrize("args, needle", [
    (("--rate", "nan"), "-r/--rate: nan is not a finite number; allowed: (0, inf)"),
    (("--rate", "0"), "-r/--rate: 0 is outside the allowed range (0, inf)"),
    (("--rate", "inf"), "-r/--rate: inf is not a finite number; allowed: (0, inf)"),
    (("--clock", "nan"), "--clock: nan is not a finite number; allowed: (0, inf)"),
    (("--clock", "-1"), "--clock: -1 is outside the allowed range (0, inf)"),
    (("--delay", "-1"), "-d/--delay: -1 is outside the allowed range [0, inf)"),
    (("--delay", "inf"), "-d/--delay: inf is not a finite number; allowed: [0, inf)"),
    (("--start-offset", "-0.5"), "--start-offset: -0.5 is outside the allowed range [0, inf)"),
    (("--start-offset", "nan"), "--start-offset: nan is not a finite number; allowed: [0, inf)"),
    (("--playback-duration", "-1"), "--playback-duration: -1 is outside the allowed range [0, inf)"),
    (("--playback-duration", "inf"), "--playback-duration: inf is not a finite number; allowed: [0, inf)"),
    (("--playback-until-sec", "-1"), "--playback-until-sec: -1 is outside the allowed range [0, inf)"),
    (("--playback-until-sec", "nan"), "--playback-until-sec: nan is not a finite number; allowed: [0, inf)"),
    (("--playback-until-nsec", "-3"), "--playback-until-nsec: -3 is outside the allowed range [0, inf)"),
    (("--playback-until-sec", "1", "--playback-until-nsec", "3"), "mutually exclusive"),
    (("--wait-for-all-acked", "-1"), "--wait-for-all-acked: -1 is outside the allowed range [0, inf)"),
    (("--regex", "("), "--regex: '(' is not a regular expression"),
    (("-x", "[a"), "--exclude-regex: '[a' is not a regular expression"),
    (("--remap", "foo"), "--remap: expected rules OLD:=NEW"),
    (("-m", "/a:=/b:=/c"), "--remap: expected rules OLD:=NEW"),
])
def test_bad_values_one_line_exit_2(ros_env, tmp_path, capsys, args, needle):
    path = synthetic_file(tmp_path / "b.mcap", n=10)
    assert railsim_main(["replay", str(path), "--quiet", *args]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("railsim replay: error: ") and needle in lines[0], lines


@pytest.mark.parametrize("text, needle", [
    ("/f:\n  reliability: reliable\n", "history and/or depth is required"),
    ("/f:\n  depth: -1\n", "/f.depth: must be an integer >= 0"),
    ("/f:\n  depth: 5\n  reliability: sometimes\n", "/f.reliability: 'sometimes' is not one of"),
    ("/f:\n  depth: 5\n  deadline: {sec: 1}\n", "/f.deadline: a duration is {sec: S, nsec: NS}"),
    ("/f:\n  depth: 5\n  lifespan: {sec: -1, nsec: 0}\n", "/f.lifespan: a duration must be >= 0"),
    ("/f:\n  depth: 5\n  colour: red\n", "unexpected key 'colour'"),
    ("- just a list\n", "expected a mapping topic -> QoS profile"),
    ("/f: [unclosed\n", "not YAML"),
])
def test_bad_qos_override_files(ros_env, tmp_path, capsys, text, needle):
    path = synthetic_file(tmp_path / "b.mcap", n=10)
    overrides = tmp_path / "o.yaml"
    overrides.write_text(text)
    assert railsim_main(["replay", str(path), "--quiet", "--qos-profile-overrides-path", str(overrides)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("railsim replay: error: --qos-profile-overrides-path: ") \
        and needle in lines[0], lines


def test_rate_nan_no_longer_hangs(ros_env, tmp_path):
    """Through the installed entry point: exit 2 at once, one line, no traceback."""
    path = synthetic_file(tmp_path / "n.mcap", n=10)
    p = subprocess.run([RAILSIM, "replay", str(path), "--rate", "nan"], cwd=REPO, env=ros_env[1],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and p.stderr.strip() == ("railsim replay: error: argument -r/--rate: nan is not a finite number; allowed: (0, inf) "
                                                    "(see railsim replay --help)")
