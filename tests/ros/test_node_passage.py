"""railsim-node playing a train passage (issue 13 item 8) over real DDS: the node's recording holds
every message of `railsim simulate --mcap` of the same passage (topic, log time, bytes; read with
an independent reader, rosbags), a subscriber in another process (this test's) receives those
bytes, the play follows real_time_factor 1 once it starts, /diagnostics says how far ahead the
computation is; bad input is one line.

The passages are short and coarse (1 and 2 wagons, dt 1e-4, round wheels, the default site at
1 kHz): what is asserted holds for any physics of the groups (identity of bytes, pacing, reporting)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from ros_harness import REPO, STARTUP_TIMEOUT_S

from railsim_node.recording.qos import parse_offered_qos

NS = 1_000_000_000
# (wagons, workers) played against the offline file: one group in one worker; two groups on two
PASSAGES = [(1, 1), (2, 2)]
# The node's physical parameters, given explicitly so that the offline run's scenario is the same.
PHYSICAL = {"dt_s": 1e-4, "speed_kmh": 90.0, "duration_s": 0.02, "output_rate_hz": 2000.0, "field_rate_hz": 500.0}
OFFLINE_SETS = ["solver.dt_s=1e-4", "vehicle.speed_kmh=90.0", "solver.duration_s=0.02",
                "output.rate_hz=2000.0", "output.field_rate_hz=500.0"]
INSTRUMENT_RATE_HZ = 1000.0  # a few thousand messages a second
# The instruments' publishers keep this many unacknowledged messages (the site's default is 1000,
# 1 s at this rate): more than a passage here has, so that this process's subscriber, which may
# fall seconds behind on a loaded machine, still gets every one (with 1000 it lost 55 of a topic
# beside a soak and two other CPU-bound processes). What a slower subscriber loses with the
# default depth is the documented QoS (docs/ros.md), not what this file tests.
INSTRUMENT_HISTORY = 10_000
PASSAGE_TIMEOUT_S = 600.0  # computing the wagon's group under the load of other jobs, then playing it
TAKE_TIMEOUT_S = 120.0  # one Python thread taking tens of thousands of messages on a loaded machine
RAILSIM = Path(sys.executable).with_name("railsim")


def _diag(msg) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The default site's instruments at INSTRUMENT_RATE_HZ, their topics' history INSTRUMENT_HISTORY."""
    data = yaml.safe_load((REPO / "msgs_config" / "instruments.yaml").read_text())
    data["defaults"]["rate_hz"] = INSTRUMENT_RATE_HZ
    data["topics"]["qos"]["depth"] = INSTRUMENT_HISTORY
    path = tmp_path_factory.mktemp("site") / "site.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _train_sets(wagons: int) -> list[str]:
    return ["train.layout=train", f"train.wagons={wagons}", "wheel.flats=[]"]


@pytest.fixture(scope="module", params=PASSAGES, ids=[f"{w}wagons-{n}workers" for w, n in PASSAGES])
def offline(request, site, tmp_path_factory) -> tuple[Path, int, int]:
    """`railsim simulate --mcap` of the passage (in its own process: --workers 1); wagons, workers."""
    wagons, workers = request.param
    path = tmp_path_factory.mktemp("offline") / "passage.mcap"
    sets = [*_train_sets(wagons), *OFFLINE_SETS]
    args = [str(RAILSIM), "simulate", *[a for s in sets for a in ("--set", s)], "--instruments", str(site),
            "--workers", "1", "--mcap", str(path)]
    p = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=PASSAGE_TIMEOUT_S)
    assert p.returncode == 0, p.stdout + p.stderr
    return path, wagons, workers


def _node_params(site: Path, wagons: int = 1, **extra) -> dict:
    return {"scenario_set": "'" + "; ".join(_train_sets(wagons)) + "'", "instruments_file": str(site), **PHYSICAL,
            **extra}


def _subscribe_raw(probe, topic_types: dict, qos: dict) -> tuple[dict[str, list], set]:
    """topic -> [(raw bytes, receive time)], and the set of topics whose publisher has matched."""
    from rclpy.event_handler import SubscriptionEventCallbacks
    from railsim_node.recording.schemas import message_class
    got: dict[str, list] = {}
    matched: set[str] = set()
    for topic, ty in topic_types.items():
        lst = got.setdefault(topic, [])
        events = SubscriptionEventCallbacks(
            matched=lambda status, topic=topic: matched.add(topic) if status.current_count > 0 else None)
        probe.node.create_subscription(message_class(ty), topic,
                                       lambda b, lst=lst: lst.append((bytes(b), time.perf_counter())),
                                       qos[topic], raw=True, event_callbacks=events)
    return got, matched


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, raw bytes) of every message, read by rosbags (not railsim's reader)."""
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def _by_topic(messages) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list] = {}
    for topic, t, data in messages:
        out.setdefault(topic, []).append((t, data))
    return out


def _diagnostics_in(path: Path) -> list[dict]:
    """The values of every /diagnostics message of a recording (read by rosbags)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    return [{**_diag(msg), "message": msg.status[0].message}
            for msg in (deserialize_message(data, DiagnosticArray)
                        for topic, _, data in _messages(path) if topic == "/diagnostics")]


def test_the_node_plays_the_passage_with_the_offline_bytes_at_real_time(probe, node_processes, site, offline,
                                                                           tmp_path):
    from railsim_node.recording import Recording
    offline, wagons, workers = offline
    off = _messages(offline)
    info = Recording(offline).topics
    topic_types = {t: i.type_name for t, i in info.items()}
    qos = {t: parse_offered_qos(i.qos_yaml)[0] for t, i in info.items()}
    counts = {t: sum(1 for m in off if m[0] == t) for t in topic_types}
    for t, q in qos.items():  # this subscriber holds the whole passage: taking one message per spin
        q.depth = max(q.depth, counts[t])  # it may fall behind the node on a loaded machine
    got, matched = _subscribe_raw(probe, topic_types, qos)

    record = tmp_path / "node.mcap"
    # exit_ack_timeout_s: at the end the node waits for this subscriber's acknowledgements as long
    # as the test allows; with the default 5 s a CI run lost the last messages of a topic of the
    # 2-wagon passage (the subscriber's DDS threads, on a loaded machine, had not acknowledged them)
    node = node_processes(_node_params(site, wagons, record_path=str(record), real_time_factor=1.0,
                                       workers=workers, start_paused=True, exit_ack_timeout_s=PASSAGE_TIMEOUT_S))
    # paused (computing ahead) until every subscription has matched the node's publisher
    assert probe.spin_until(lambda: matched >= set(topic_types), STARTUP_TIMEOUT_S), (matched, node.log())
    reliable = [t for t in topic_types if t != "/clock"]  # /clock: best effort, depth 1 (ROS convention)
    assert probe.trigger("resume").success
    # spinning meanwhile (the instruments' publishers keep the last INSTRUMENT_HISTORY unacknowledged messages)
    assert probe.spin_until(lambda: node.proc.poll() is not None, PASSAGE_TIMEOUT_S), node.log()
    assert node.wait(0) == 0, node.log()
    total = sum(1 for m in off if m[0] in reliable)
    # what the node's writers delivered before it exited is in this process's readers: taken here
    probe.spin_until(lambda: sum(len(got[t]) for t in reliable) >= total, TAKE_TIMEOUT_S)

    # the node's recording: every message of the offline file, same topic, log time and bytes, in
    # the same order; only /diagnostics (the node's own wall-clock figures) is added
    live = _messages(record)
    assert [m for m in live if m[0] != "/diagnostics"] == off
    assert {m[0] for m in live} == {m[0] for m in off} | {"/diagnostics"}
    # the subscriber in this process received those bytes, each once, in order
    in_file = _by_topic(off)
    for topic in reliable:
        assert [data for data, _ in got[topic]] == [data for _, data in in_file[topic]], (
            topic, len(got[topic]), len(in_file[topic]), node.log())
    assert {data for data, _ in got["/clock"]} <= {data for _, data in in_file["/clock"]}

    # paced at real_time_factor 1: never ahead of the wall clock (the pacer's target), so the
    # samples' sim-time span took at least that much wall time to arrive
    load = [t for t in topic_types if t.endswith("/load")][0]
    first, last = got[load][0][1], got[load][-1][1]
    sim_span_s = (in_file[load][-1][0] - in_file[load][0][0]) / NS
    assert last - first >= 0.8 * sim_span_s - 0.2, (last - first, sim_span_s)  # 0.2 s: one tick's batch each end

    # /diagnostics, as the node published them (its recording: while paused the node publishes
    # none, so a subscriber that matched late may see only the play): computed ahead before
    # playing, then played without a stall to the end
    diagnostics = _diagnostics_in(record)
    states = [d["passage_state"] for d in diagnostics]
    assert "computing" in states and states[-1] == "done", states
    final = diagnostics[-1]
    end_s = float(final["passage_end_s"])
    assert float(final["computed_s"]) == pytest.approx(end_s) and float(final["ahead_s"]) == 0.0
    assert float(final["sim_time_s"]) == pytest.approx(end_s)
    assert final["groups_done"] == final["n_groups"] == str(wagons)
    assert final["stalls"] == "0", final
    playing = [d for d in diagnostics if d["passage_state"] == "playing"]
    assert playing and max(float(d["ahead_s"]) for d in playing) > 0
    assert all(float(d["ahead_s"]) == pytest.approx(float(d["computed_s"]) - float(d["sim_time_s"]), abs=1e-9)
               for d in diagnostics)


@pytest.mark.parametrize("value, words", [("0", ["workers", "[1, 64]"]), ("65", ["workers", "[1, 64]"]),
                                          ("1.5", ["workers", "[1, 64]"])])
def test_workers_out_of_range_is_one_line(node_processes, site, value, words):
    node = node_processes(_node_params(site, workers=float(value) if "." in value else int(value)))
    assert node.wait(STARTUP_TIMEOUT_S) == 2, node.log()
    lines = [ln for ln in node.log().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("railsim-node: error: parameter workers"), lines
    assert all(w in lines[0] for w in words), lines


def test_reset_and_step_are_refused_and_the_default_site_is_said(probe, node_processes):
    # dt 1e-5: the default site's 50 kHz needs a probe rate it divides
    node = node_processes({"scenario_set": "'" + "; ".join(_train_sets(1)) + "'", **dict(PHYSICAL, dt_s=1e-5),
                           "start_paused": True, "record_path": "''"})  # '': no recording into recordings/
    assert probe.wait_for_publishers(["/railsim/instruments/detector"]), node.log()
    for name in ("reset", "step"):
        answer = probe.trigger(name)
        assert not answer.success and "train passage" in answer.message
    assert probe.trigger("pause").success is False  # start_paused: already paused
    assert "the default site, msgs_config/instruments.yaml" in node.log()


@pytest.mark.parametrize("compute_factor, rtf, groups", [(0.1, 1.0, 3), (0.5, 1.0, 10), (0.9, 1.0, 60),
                                                         (2.0, 1.0, 5), (0.3, 0.25, 8), (0.05, 2.0, 20)])
def test_the_start_rule_lets_a_steady_computation_play_without_stalling(compute_factor, rtf, groups):
    """Groups of equal stretches final one by one at a steady compute rate: started where the
    rule first says so, the play at rtf never needs a sample that is not final yet."""
    from railsim_node.ros.passage_player import lead_suffices
    stretch_s = 0.4
    total_s = groups * stretch_s
    arrivals = [(k + 1) * stretch_s / compute_factor for k in range(groups)]  # wall time group k is final
    # the player starts at the latest when everything is computed
    start = next(w for k, w in enumerate(arrivals, 1)
                 if k == groups or lead_suffices(k * stretch_s, total_s, k * stretch_s / w, k, rtf))
    for k in range(1, groups):  # just before group k + 1 is final, k stretches are
        t = arrivals[k]
        if t > start:
            assert min(total_s, rtf * (t - start)) <= k * stretch_s + 1e-9, (k, t, start)
    if compute_factor >= rtf:
        assert start == arrivals[0]  # faster than the play: one group ahead is enough


def test_the_start_rule_waits_for_a_group_and_plays_at_once_at_factor_0():
    from railsim_node.ros.passage_player import lead_suffices
    assert not lead_suffices(0.0, 10.0, 0.0, 0, 1.0)
    assert lead_suffices(0.0, 10.0, 0.0, 0, 0.0)
    assert lead_suffices(1.0, 10.0, 1.5, 1, 1.0)  # computing faster than playing: one group suffices
    assert not lead_suffices(8.0, 10.0, 0.5, 2, 1.0)  # needs 5 s plus one mean stretch (4 s)
    assert lead_suffices(9.0, 10.0, 0.5, 3, 1.0)  # 5 s plus 3 s


class _Feed:
    """A passage of `end_steps` steps, one message a step, final up to `computed_steps`. Steps of
    2^-10 s and ticks of 0.125 s: 128 steps a tick at rtf 1, exactly (the pacer floors)."""

    dt_s, n_groups, groups_done, failure, full = 2.0 ** -10, 4, 1, None, False
    rate = 10.0  # far faster than the play: the start rule lets it start at once

    def __init__(self, end_steps: int, computed_steps: int):
        self.end_steps, self.computed_steps = end_steps, computed_steps
        self.taken = 0  # steps whose message went out

    def stamp(self, k: int) -> int:
        return int(round(k * self.dt_s * 1e9))

    @property
    def complete(self) -> bool:
        return self.computed_steps == self.end_steps

    def compute_factor(self, now: float) -> float:
        return self.rate

    def take(self, up_to_ns):
        out = []
        while self.taken < self.computed_steps and (up_to_ns is None or self.stamp(self.taken + 1) <= up_to_ns):
            self.taken += 1
            out.append(("/x", b"%d" % self.taken, self.stamp(self.taken)))
        return out


class _Out:
    def __init__(self):
        self.sent, self.statuses = [], []

    def publish_wire(self, entries):
        self.sent += [stamp for _, _, stamp in entries]

    def publish_diagnostics(self, status):
        self.statuses.append(dict(status.extra) | {"level_lag_s": status.lag_s})


class _Log:
    def info(self, text):
        pass

    warning = error = info


def _player(feed, rtf: float):
    from railsim_node.ros.passage_player import PassagePlayer
    params = {"real_time_factor": rtf, "chunk_period_s": 0.1, "start_paused": False}
    ended = []
    player = PassagePlayer(feed, _Out(), params.__getitem__, _Log(), ended.append)
    return player, ended


def test_a_stall_publishes_what_is_final_says_so_and_resumes_without_a_burst():
    feed = _Feed(end_steps=1024, computed_steps=300)
    player, ended = _player(feed, rtf=1.0)
    for k in range(4):  # t = 0 .. 0.375 s: 128 steps a tick at rtf 1, but only 300 are final
        player.tick(k * 0.125)
    assert player.published_steps == 300 and player.phase == "stalled" and player.stalls == 1
    last = player.out.statuses[-1]
    assert last["passage_state"] == "stalled" and last["level_lag_s"] == pytest.approx(84 * feed.dt_s)  # WARN
    feed.computed_steps = 700  # the next groups are in
    player.tick(0.5)
    assert player.published_steps == 428  # one tick's worth at rtf 1 from the stall, no catch-up
    assert player.phase == "playing" and float(player.out.statuses[-1]["ahead_s"]) == pytest.approx(272 * feed.dt_s)
    feed.computed_steps = 1024
    t = 0.625
    while not ended:
        player.tick(t)
        t += 0.125
    assert ended == [0] and player.phase == "done" and player.stalls == 1
    assert player.out.sent == [feed.stamp(k) for k in range(1, 1025)]  # every message once, in order


def test_factor_0_publishes_what_is_final_at_once_and_ends():
    feed = _Feed(end_steps=1024, computed_steps=300)
    player, ended = _player(feed, rtf=0.0)
    player.tick(0.0)
    assert player.published_steps == 300 and player.phase == "playing"  # not "stalled": no target to miss
    feed.computed_steps = 1024
    player.tick(0.125)
    assert ended == [0] and player.out.sent == [feed.stamp(k) for k in range(1, 1025)]


class _LateEndFeed(_Feed):
    """Every step final, and the end message (the passage's last /clock, stamped at its end)
    queued only later, with `complete`: the feed thread was slow in between (a loaded machine)."""

    def __init__(self, end_steps: int):
        super().__init__(end_steps, end_steps)
        self.end_queued = self.end_taken = False

    @property
    def complete(self) -> bool:
        return self.end_queued

    def take(self, up_to_ns):
        out = super().take(up_to_ns)
        end_ns = self.stamp(self.end_steps)
        if self.end_queued and not self.end_taken and (up_to_ns is None or end_ns <= up_to_ns):
            self.end_taken = True
            out.append(("/clock", b"end", end_ns))
        return out


def test_an_end_message_queued_after_the_play_caught_up_goes_out_and_the_passage_ends():
    feed = _LateEndFeed(end_steps=1024)
    player, ended = _player(feed, rtf=0.0)
    player.tick(0.0)
    assert player.published_steps == 1024 and not ended  # all published, the end not queued yet
    feed.end_queued = True
    player.tick(0.125)
    assert ended == [0] and player.phase == "done"
    assert player.out.sent == [feed.stamp(k) for k in range(1, 1025)] + [feed.stamp(1024)]


def test_a_slow_computation_waits_for_its_lead_unless_the_buffer_is_full():
    feed = _Feed(end_steps=1024, computed_steps=300)
    feed.rate = 0.1  # the rule wants 90 % of the passage ahead
    player, _ = _player(feed, rtf=1.0)
    player.tick(0.0)
    assert player.phase == "computing" and player.published_steps == 0
    feed.full = True  # the feed waits for the play: waiting longer would never start
    player.tick(0.125)
    assert player.phase == "playing"


def test_the_feed_holds_at_most_its_bound_of_messages(site):
    import threading
    from railsim_node.instruments import load_instruments
    from railsim_node.instruments.instrument_set import probes_for
    from railsim_node.passage import plan_passage
    from railsim_node.ros.passage_messages import PassageMessages
    from railsim_node.ros.passage_player import PassageFeed
    from railsim_node.sim import load_scenario
    scenario = load_scenario(None, [*_train_sets(1), *OFFLINE_SETS])
    config = load_instruments(site)
    plan = plan_passage(scenario, probes_for(config, scenario), config.probe_every)
    feed = PassageFeed(plan, config, PassageMessages(scenario, config, "wheel\n0\n"), 1, max_pending_bytes=100)
    feed._add([("/x", b"a" * 60, 1)])
    assert not feed.full
    feed.wait_for_room()  # returns: under the bound
    feed._add([("/x", b"b" * 60, 2)])
    assert feed.full
    waiter = threading.Thread(target=feed.wait_for_room)
    waiter.start()
    assert [m[2] for m in feed.take(1)] == [1]
    waiter.join(30)
    assert not waiter.is_alive() and not feed.full


def _children(pid: int) -> set[int]:
    out = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out |= {int(c) for c in (task / "children").read_text().split()}
        except OSError:
            pass
    return out


def test_sigint_mid_passage_stops_closes_the_recording_and_leaves_no_worker(probe, node_processes, site, tmp_path):
    """Stopped while its one worker computes the second of three groups: the node ends at once,
    its recording complete, and the worker with it (not only one that is still starting up)."""
    import signal
    from diagnostic_msgs.msg import DiagnosticArray
    from railsim_node.recording import Recording
    done = []
    probe.node.create_subscription(DiagnosticArray, "/diagnostics",
                                   lambda m: done.append(int(_diag(m).get("groups_done", 0))), 100)
    record = tmp_path / "cut.mcap"
    node = node_processes(_node_params(site, 3, record_path=str(record), real_time_factor=1.0, workers=1))
    assert probe.spin_until(lambda: done and done[-1] >= 1, PASSAGE_TIMEOUT_S), node.log()
    workers = _children(node.proc.pid)
    assert workers, node.log()
    node.signal(signal.SIGINT)
    started = time.monotonic()
    assert node.wait(STARTUP_TIMEOUT_S) == 0, node.log()
    assert time.monotonic() - started < 3.0, node.log()  # the group still computing does not hold it up
    assert Recording(record).complete  # closed with its summary
    # the worker dies with the node (its parent's death signal): none left computing
    assert probe.spin_until(lambda: not any(Path(f"/proc/{p}").exists() for p in workers), 10), \
        [p for p in workers if Path(f"/proc/{p}").exists()]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text()
    except OSError:  # gone meanwhile
        return ""


def _new_worker(probe, node, old: set[int]) -> int:
    """The pid of a passage worker of `node` not in `old`, once it exists (the resource tracker,
    also a child, is not a worker)."""
    found: list[int] = []

    def appeared() -> bool:
        found[:] = sorted(p for p in _children(node.proc.pid) - old if "spawn_main" in _cmdline(p))
        return bool(found)

    assert probe.spin_until(appeared, STARTUP_TIMEOUT_S), node.log()
    return found[0]


def test_a_killed_worker_has_its_groups_rerun_and_the_passage_completes(probe, node_processes, site, tmp_path):
    """The worker killed as soon as it exists (waiting for anything first would race with it
    finishing its group); /diagnostics read from the recording, which holds every one the node
    published (a subscriber may match only after a passage this short has ended). dt 2e-5: the
    group computes for seconds, not one."""
    import signal
    from railsim_node.recording import Recording
    record = tmp_path / "rerun.mcap"
    node = node_processes(_node_params(site, 1, record_path=str(record), real_time_factor=0.0, workers=1,
                                       dt_s=2e-5))
    os.kill(_new_worker(probe, node, set()), signal.SIGKILL)
    assert probe.spin_until(lambda: node.proc.poll() is not None, PASSAGE_TIMEOUT_S), node.log()
    assert node.wait(0) == 0, node.log()
    assert "rerunning 1 unfinished group(s) on a fresh pool" in node.log()
    assert Recording(record).complete
    diagnostics = _diagnostics_in(record)
    states = [d["passage_state"] for d in diagnostics]
    assert states and states[-1] == "done" and "failed" not in states, states
    assert diagnostics[-1]["groups_done"] == "1"


def test_a_second_worker_death_fails_the_passage_in_one_line_and_the_node_stays_up(probe, node_processes, site,
                                                                                    tmp_path):
    """Both the worker and the one that reruns its groups killed, each as soon as it exists: the
    passage stops (one line on the log, state failed in /diagnostics: read from the recording, as
    `recover` completes it), its recording has no summary (it does not look complete), and the
    node answers its services until it is stopped."""
    import signal
    from railsim_node.recording import Recording
    from railsim_node.recording.recover import recover
    record = tmp_path / "failed.mcap"
    node = node_processes(_node_params(site, 2, record_path=str(record), real_time_factor=0.0, workers=1,
                                       exit_on_done=False))
    first = _new_worker(probe, node, set())
    os.kill(first, signal.SIGKILL)
    assert probe.spin_until(lambda: "rerunning 2 unfinished group(s)" in node.log(), STARTUP_TIMEOUT_S), node.log()
    os.kill(_new_worker(probe, node, {first}), signal.SIGKILL)
    assert probe.spin_until(lambda: "train passage failed" in node.log(), STARTUP_TIMEOUT_S), node.log()
    errors = [ln for ln in node.log().splitlines() if "train passage failed" in ln]
    assert len(errors) == 1 and "died again" in errors[0] and "without its summary" in errors[0], node.log()
    assert node.proc.poll() is None, node.log()  # exit_on_done false: the node stays up
    answer = probe.trigger("pause")
    assert not answer.success and "failed" in answer.message
    assert record.exists() and not Recording(record).complete
    node.signal(signal.SIGINT)
    assert node.wait(STARTUP_TIMEOUT_S) == 1, node.log()
    assert not Recording(record).complete  # closing the node did not add a summary
    recovered = tmp_path / "recovered.mcap"
    recover(record, recovered)
    failed = [d["message"] for d in _diagnostics_in(recovered) if d["passage_state"] == "failed"]
    assert len(failed) == 1 and "a worker process died again" in failed[0], failed


# A real solver failure through the node's scenario, as the command's test has it
# (tests/trains/test_passage_cli.py): Newton gets two iterations, enough for round wheels at dt
# 1e-4 but not at a flat's impact. The flat is on the last wagon's leading wheel (wheel 20 of 6
# wagons), so groups 0-2 run whole and group 3 (core wagon 3, which holds wagon 5 within the
# flats' two-wagon reach) fails at the impact; that group starts after the passage's t = 0 (a
# flat group, 55 m of influence, on the fourth wagon of a train starting 20 m before the site), so
# its own time and the passage's differ.
FAILING_WAGONS = 6
FAILING_SETS = ["train.wheels=[{index: 20, flats: [{length_m: 0.1}]}]", "solver.newton_max_iter=2",
                "vehicle.start_position_m=-20.0"]


def _planned(site: Path, sets: list[str]):
    """(scenario, instruments, plan) of the passage the node plays with these scenario sets."""
    from railsim_node.instruments import load_instruments
    from railsim_node.instruments.instrument_set import probes_for
    from railsim_node.passage import plan_passage
    from railsim_node.sim import load_scenario
    scenario = load_scenario(None, [*sets, *OFFLINE_SETS])
    config = load_instruments(site)
    return scenario, config, plan_passage(scenario, probes_for(config, scenario), config.probe_every)


def _failing_group_span_s(site: Path) -> tuple[float, float]:
    """(start, end) of the failing group 3 in the passage's time, from its plan."""
    scenario, _, plan = _planned(site, [*_train_sets(FAILING_WAGONS), *FAILING_SETS])
    group, dt_s = plan.groups[3], scenario.solver.dt_s
    assert list(group.wheels) == [12, 13, 14, 15] and group.start_step > 0
    return group.start_step * dt_s, (group.start_step + group.n_steps) * dt_s


@pytest.mark.parametrize("exit_on_done", [False, True], ids=["stays-up", "exit-on-done"])
def test_a_group_whose_solver_fails_fails_the_passage_in_one_line(probe, node_processes, site, tmp_path,
                                                                   exit_on_done):
    """The passage stops: one line on the log naming the group, its wheels and the passage time,
    state failed in /diagnostics, the recording without its summary (`recover` completes what was
    published, the failure included: /diagnostics are read from there, since a subscriber may
    match only after the failure); the node stays up (its services answer) unless exit_on_done,
    when it exits 1."""
    import re
    import signal
    from railsim_node.recording import Recording
    from railsim_node.recording.recover import recover
    record = tmp_path / "solver.mcap"
    params = _node_params(site, FAILING_WAGONS, record_path=str(record), real_time_factor=0.0, workers=1,
                          exit_on_done=exit_on_done)
    params["scenario_set"] = "'" + "; ".join([*_train_sets(FAILING_WAGONS), *FAILING_SETS]) + "'"
    node = node_processes(params)
    if exit_on_done:
        assert probe.spin_until(lambda: node.proc.poll() is not None, PASSAGE_TIMEOUT_S), node.log()
        assert node.wait(0) == 1, node.log()
    else:
        assert probe.spin_until(lambda: "train passage failed" in node.log(), PASSAGE_TIMEOUT_S), node.log()
        assert node.proc.poll() is None, node.log()  # the node stays up
        answer = probe.trigger("pause")
        assert not answer.success and "failed" in answer.message

    errors = [ln for ln in node.log().splitlines() if "train passage failed" in ln]
    assert len(errors) == 1, node.log()
    line = errors[0]
    assert "train passage failed: wheel group 3 (wheels 12-15) failed " in line, line
    assert "Newton-Raphson did not converge" in line and "without its summary" in line, line
    # the passage time: group 3's start (its plan) plus its own time into its run
    start_s, end_s = _failing_group_span_s(site)
    into_s = float(re.search(r"failed ([0-9.]+) s into its run", line).group(1))
    assert 0 < into_s < end_s - start_s, line
    assert f"at sim time {start_s + into_s:.6f} s" in line, line

    assert record.exists() and not Recording(record).complete
    if not exit_on_done:
        node.signal(signal.SIGINT)
        assert node.wait(STARTUP_TIMEOUT_S) == 1, node.log()
        assert not Recording(record).complete  # closing the node did not add a summary
    recovered = tmp_path / "recovered.mcap"
    recover(record, recovered)
    assert Recording(recovered).complete
    diagnostics = _diagnostics_in(recovered)
    failed = [d for d in diagnostics if d["passage_state"] == "failed"]
    assert len(failed) == 1 and diagnostics[-1] is failed[0], [d["passage_state"] for d in diagnostics]
    assert "wheel group 3 (wheels 12-15)" in failed[0]["message"], failed
    assert failed[0]["groups_done"] == "3" and failed[0]["n_groups"] == str(FAILING_WAGONS), failed


class _FailingPassage:
    """What the feed streams, failing with `error` (not a solver's, nor a worker's death)."""

    instrument_set = None

    def __init__(self, error: BaseException):
        self.error = error

    def stream(self, map):
        raise self.error
        yield  # a generator, as Passage.stream: the error comes when the feed asks for the first group


class _StatusOut(_Out):
    """_Out that keeps each /diagnostics status's state and failure too; nothing recorded."""

    recorder = None

    def publish_diagnostics(self, status):
        super().publish_diagnostics(status)
        self.statuses[-1] |= {"state": status.state, "failure": status.failure}


class _Lines:
    def __init__(self):
        self.errors = []

    def info(self, text):
        pass

    warning = info

    def error(self, text):
        self.errors.append(text)


FEED_END_TIMEOUT_S = 30.0  # the feed's thread ends at once here; a hang fails the test after this


@pytest.mark.parametrize("start_paused", [False, True], ids=["playing", "paused"])
@pytest.mark.parametrize("error, reason", [(RuntimeError("a group's input cannot be read\n  details"),
                                            "a group's input cannot be read"),
                                           (KeyboardInterrupt(), "KeyboardInterrupt"),
                                           (SystemExit("interrupted"), "interrupted")],
                         ids=["RuntimeError", "KeyboardInterrupt", "SystemExit"])
def test_any_error_of_the_feed_fails_the_passage_in_one_line(site, error, reason, start_paused):
    """Whatever ends the feed's thread, even a BaseException that is not an Exception: the
    player fails the passage with one line (log and /diagnostics, state failed) at its next tick,
    paused or not, and ends once; it never waits for messages that will not come."""
    from types import SimpleNamespace
    from railsim_node.ros.passage_messages import PassageMessages
    from railsim_node.ros.passage_player import PassageFeed, PassagePlayer
    scenario, config, plan = _planned(site, _train_sets(1))
    feed = PassageFeed(plan, config, PassageMessages(scenario, config, "wheel\n0\n"), 1)
    feed._passage = _FailingPassage(error)
    params = {"real_time_factor": 1.0, "chunk_period_s": 0.1, "start_paused": start_paused}
    log, ended = _Lines(), []
    player = PassagePlayer(feed, _StatusOut(), params.__getitem__, log, ended.append)
    feed.start(0.0)
    feed._thread.join(FEED_END_TIMEOUT_S)
    assert not feed._thread.is_alive()
    assert feed.failure == reason and not feed.complete
    player.tick(0.125)
    assert ended == [1] and player.phase == "failed"
    assert log.errors == [f"train passage failed: {reason}; nothing recorded"]
    last = player.out.statuses[-1]
    assert last["passage_state"] == "failed" and last["state"] == "failed" and last["failure"] == reason
    player.tick(0.25)
    assert ended == [1] and len(log.errors) == 1  # once
    for answer in (player.srv_pause(None, SimpleNamespace()), player.srv_resume(None, SimpleNamespace())):
        assert not answer.success and "state failed" in answer.message
