"""The node playing a train passage (`train.layout: train`, as `railsim simulate` decides one): the
wheel groups computed ahead on local processes, their messages published at real_time_factor.

PassageFeed, a thread of the node's process, streams the passage (railsim_node.passage) with its
groups run on `workers` spawned processes (passage_workers.py), never in the node's process: the
core holds the GIL for a whole step() call and would stall the node's timer. The workers end with
the feed (a node stopped mid-passage leaves none computing); one that dies has its unfinished
groups rerun once on a fresh pool, a second death fails the passage (the recording is then closed
without its summary, the node stays up unless exit_on_done). The feed turns each group's newly
final stretch into wire messages with the code of the offline recording (passage_messages.py), so
the node publishes and records the bytes `railsim simulate --mcap` writes. PassagePlayer, on the node's timer, lets them out as the Pacer says (pacer.py, in steps
of the scenario's dt): every message once, in the stream's order.

When to start at real_time_factor r > 0: once the passage computed ahead, A seconds of sim time,
lets the rest play without stalling at the compute rate C measured so far (sim s per wall s since
the node started computing): A >= T (1 - C / r) for a passage of T s (nothing more when C >= r),
plus one group's mean stretch for the lumps in which groups arrive, or once the lead reaches its
bound (MAX_PENDING_BYTES of messages: the feed waits there for the play). r = 0 publishes what is
final at once. If the computation still falls behind, the player publishes what is final, reports the
state `stalled` (/diagnostics WARN) and goes on at r from there when more is final (no catch-up
burst). /diagnostics adds ahead_s (computed and not yet published), computed_s, passage_end_s,
groups_done, n_groups, compute_factor (C) and stalls to the node's values.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import replace
from typing import Callable

from ..instruments import load_instruments
from ..passage import Passage
from ..passage.prepare import prepare_passage
from ..sim import ParameterError, SimulationError
from .diagnostics import ChunkStats, NodeStatus
from .node_outputs import NodeOutputs, SinkSettings
from .pacer import FactorMeter, Pacer
from .params import WORKERS_RANGE
from .passage_messages import TRUTH_ATTACHMENT, PassageMessages, Wire
from .passage_workers import WorkerDiedError, passage_pool
from .topics import TopicMap

INITIAL_COST_PER_STEP_S = 1e-5  # publishing cost per dt step until measured (the pacer's budget)
# The lead's bound (memory): a 30 s passage's messages at 50 kHz would be gigabytes.
MAX_PENDING_BYTES = 256 * 2**20
FEED_JOIN_S = 1.0  # at shutdown, how long to wait for the feed thread (it stops between groups)
UNAVAILABLE = "a train passage plays once: ~/reset and ~/step are not available (restart the node)"


def plays_passage(scenario) -> bool:
    """The node plays a passage where `railsim simulate` runs one: a train of wagons."""
    return scenario.train.layout == "train"


def checked_workers(value) -> int:
    lo, hi = WORKERS_RANGE
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value) \
            or not lo <= value <= hi:
        raise ParameterError(f"parameter workers: {value!r} must be a whole number in [{lo:g}, {hi:g}]")
    return int(value)


def lead_suffices(ahead_s: float, total_s: float, compute_factor: float, groups_done: int,
                  real_time_factor: float) -> bool:
    """The start rule (module docstring): can a passage of total_s, computed up to ahead_s at
    compute_factor sim s per wall s, play from its start at real_time_factor without stalling?"""
    if real_time_factor <= 0:
        return True
    if groups_done == 0:
        return False
    needed_s = total_s * (1.0 - compute_factor / real_time_factor) if compute_factor < real_time_factor else 0.0
    return ahead_s >= needed_s + ahead_s / groups_done


class PassageFeed:
    """The passage's messages, computed ahead in a thread; `take` hands them out in order."""

    def __init__(self, plan, config, messages: PassageMessages, workers: int,
                 max_pending_bytes: int = MAX_PENDING_BYTES, warn: Callable[[str], None] = lambda line: None):
        """warn(line): told (from the feed's thread) when a dead worker's groups are rerun."""
        self.plan = plan
        self._warn = warn
        self.max_pending_bytes = max_pending_bytes
        self._passage = Passage(plan, config)
        self._messages = messages
        self.workers = min(workers, len(plan.groups))
        self.n_groups, self.end_steps = len(plan.groups), plan.end_step
        self.dt_s = plan.scenario.solver.dt_s
        self._lock = threading.Condition()
        self._pending: deque[Wire] = deque()  # final and not yet taken, in publishing order
        self._pending_bytes = 0
        self.computed_steps = 0  # the passage is final up to this step
        self.groups_done = 0
        self.complete = False  # every group in and the passage's end on /clock queued
        self.failure: str | None = None  # one line: why the passage cannot go on
        self.started_s = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="railsim passage feed", daemon=True)

    def start(self, now_s: float) -> None:
        self.started_s = now_s
        self._thread.start()

    def stop(self) -> None:
        """Ask the thread to stop after the current group; wait for it briefly (its workers die
        with it, at the latest when this process ends)."""
        self._stop.set()
        with self._lock:
            self._lock.notify_all()
        if self._thread.is_alive():
            self._thread.join(FEED_JOIN_S)

    def compute_factor(self, now_s: float) -> float:
        """Sim seconds computed per wall second since the start."""
        wall = now_s - self.started_s
        return self.computed_steps * self.dt_s / wall if wall > 0 else 0.0

    def take(self, up_to_ns: int | None) -> list[Wire]:
        """The pending messages stamped up to `up_to_ns` (None: all)."""
        out = []
        with self._lock:
            q = self._pending
            while q and (up_to_ns is None or q[0][2] <= up_to_ns):
                out.append(q.popleft())
            self._pending_bytes -= sum(len(data) for _, data, _ in out)
            self._lock.notify_all()
        return out

    @property
    def full(self) -> bool:
        """The lead is at its bound: the feed waits for the play to take some."""
        with self._lock:
            return self._pending_bytes >= self.max_pending_bytes

    def wait_for_room(self) -> None:
        """Until the pending messages are under the bound (or the feed is stopped)."""
        with self._lock:
            self._lock.wait_for(lambda: self._pending_bytes < self.max_pending_bytes or self._stop.is_set())

    def _add(self, msgs: list[Wire], block=None) -> None:
        with self._lock:
            self._pending.extend(msgs)
            self._pending_bytes += sum(len(data) for _, data, _ in msgs)
            if block is not None:
                self.groups_done += 1
                if len(block.probe_time_s):
                    self.computed_steps = int(round(float(block.probe_time_s[-1]) / self.dt_s))

    def _run(self) -> None:
        """The thread. Whatever error ends it (of any kind, even one that is not an Exception),
        `failure` says in one line: the player never waits for messages that will not come."""
        try:
            self._compute()
        except SimulationError as exc:  # names the group, its wheels and its own time; time_s is the passage's
            self.failure = f"{exc} (at sim time {exc.time_s:.6f} s)"
        except WorkerDiedError as exc:
            self.failure = str(exc)
        except BaseException as exc:  # noqa: BLE001  (e.g. a file the groups cannot read: said in one line)
            text = str(exc).strip().splitlines()
            self.failure = text[0] if text else type(exc).__name__

    def _compute(self) -> None:
        with passage_pool(self.workers, on_restart=self._restarted) as map_:
            stream = self._passage.stream(map=map_)
            try:
                for block, readings, _ in stream:
                    self._add(self._messages.group(self._passage.instrument_set, block, readings), block)
                    self.wait_for_room()
                    if self._stop.is_set():
                        return
            finally:
                stream.close()
        self._add(self._messages.end())
        self.complete = True

    def _restarted(self, unfinished: int) -> None:
        self._warn(f"workers: a worker process died (killed or out of memory); rerunning {unfinished} unfinished "
                   f"group(s) on a fresh pool")


class _NodeTopics:
    """The passage's topics and the node's own /diagnostics, read as NodeOutputs reads a builder
    (the passage's /clock is among its messages, not the node's per chunk)."""

    def __init__(self, messages: PassageMessages, topic_map: TopicMap):
        self._types, self._qos = messages.topic_types(), messages.qos()
        self._diagnostics = []
        if "diagnostics" in topic_map and topic_map["diagnostics"].enabled:
            spec = topic_map["diagnostics"]
            self._types[spec.name], self._qos[spec.name] = spec.type, spec.qos_profile()
            self._diagnostics = [spec.name]

    def topic_types(self) -> dict[str, str]:
        return dict(self._types)

    def qos(self) -> dict:
        return dict(self._qos)

    def topic_of(self, key: str) -> list[str]:
        return list(self._diagnostics) if key == "diagnostics" else []


class _Run:
    """What NodeOutputs reads of a run when the view is off: its scenario."""

    def __init__(self, scenario):
        self.scenario = scenario


class PassagePlayer:
    """The node's passage: the feed, the outputs, the pacing; `tick` on the node's timer.

    Built for a node by `for_node`; the parts are given here so that the pacing is tested with
    made-up times, a feed and outputs of the test's own (tests/ros/test_node_passage.py)."""

    def __init__(self, feed, out, param: Callable[[str], object], log, on_end: Callable[[int], None]):
        """feed: a PassageFeed (computed_steps, take, ...); out: NodeOutputs (publish_wire,
        publish_diagnostics); param(name): a node parameter's value; on_end(exit code)."""
        self.feed, self.out, self._p, self._log, self._on_end = feed, out, param, log, on_end
        self.dt_s, self.end_steps = feed.dt_s, feed.end_steps
        self.pacer = Pacer(self.dt_s, INITIAL_COST_PER_STEP_S)
        self._factors = FactorMeter()
        self.published_steps = 0
        self.phase = "computing"  # computing (not enough ahead yet) | playing | stalled | done | failed
        self.paused = bool(param("start_paused"))
        self.stalls = 0
        self.lag_s = 0.0
        self._chunk = ChunkStats()  # the last tick's publishing
        self._failure: str | None = None

    @classmethod
    def for_node(cls, node, scenario, topic_map: TopicMap, on_end: Callable[[int], None]) -> "PassagePlayer":
        """The passage of `scenario` with the node's parameters: checked (one ParameterError
        line), its outputs opened, the latched messages out and the feed computing."""
        p = lambda name: node.get_parameter(name).value  # noqa: E731
        log = node.get_logger()
        workers = checked_workers(p("workers"))
        config = load_instruments(p("instruments_file") or None)
        prepared = prepare_passage(scenario, config)
        log.info("train passage: duration_s is not used; the passage plays from t = 0 until its last wheel "
                 "has left the site's influence")
        if not p("instruments_file"):
            log.info("train passage: no instruments_file given: the default site, msgs_config/instruments.yaml")
        truth, plan = prepared.truth_csv, prepared.plan
        messages = PassageMessages(scenario, config, truth, topic_map)
        feed = PassageFeed(plan, config, messages, workers, warn=log.warning)
        settings = SinkSettings.from_parameters(p)
        if settings.rerun and settings.rerun != "off":
            log.info("rerun: a train passage runs its wagons in separate windows and has no one 3D scene; "
                     "the view is off (`railsim view RECORDING.mcap -o F.rrd` draws the passage's site)")
        out = NodeOutputs(replace(settings, rerun="off"), _NodeTopics(messages, topic_map), node.create_publisher,
                          warn=log.warning)
        out.open_sinks(_Run(scenario), attachments={TRUTH_ATTACHMENT: (truth.encode(), "text/csv")})
        player = cls(feed, out, p, log, on_end)
        out.publish_wire(messages.latched())
        feed.start(time.monotonic())
        log.info(f"train passage {scenario.name}: {plan.n_wheels} wheels in {feed.n_groups} groups, "
                 f"{feed.end_steps * feed.dt_s:.3f} s, computed on {feed.workers} worker process(es)"
                 + (f", recording to {out.recorder.paths[0]}" if out.recorder else ""))
        player.publish_diagnostics(time.monotonic())
        return player

    # --- playing ------------------------------------------------------------------------------------

    @property
    def sim_time_s(self) -> float:
        return self.published_steps * self.dt_s

    def tick(self, now: float) -> None:
        """One timer tick at `now` (s of a monotonic clock)."""
        if self.phase in ("done", "failed"):
            return
        if self.feed.failure is not None:  # also while paused: the groups compute on, and can fail
            self._fail(self.feed.failure, now)
            return
        if self.paused:
            return
        rtf = float(self._p("real_time_factor"))
        if self.phase == "computing":
            if not self._lead_suffices(now, rtf):
                self.publish_diagnostics(now)
                return
            self.phase = "playing"
            self.reanchor(now)
        self._factors.running(now, time.process_time(), self.sim_time_s)
        self._play(now, rtf)
        # complete: the end messages are queued, possibly after the play caught up with the last
        # group (a tick then has no step to publish them with): they all go out now
        if self.feed.complete and self.published_steps >= self.feed.computed_steps:
            self.out.publish_wire(self.feed.take(None))
            self.phase = "done"
            self.publish_diagnostics(now)
            self._log.info(f"done: the passage's {self.sim_time_s:.4f} s published ({self.stalls} stall(s))")
            self._on_end(0)
            return
        self.publish_diagnostics(now)

    def _lead_suffices(self, now: float, rtf: float) -> bool:
        feed = self.feed
        return feed.complete or feed.full or lead_suffices(feed.computed_steps * self.dt_s, self.end_steps * self.dt_s,
                                              feed.compute_factor(now), feed.groups_done, rtf)

    def _play(self, now: float, rtf: float) -> None:
        """Publish what the pacer lets out of what is final."""
        want = self.pacer.plan(now, self.published_steps, rtf, float(self._p("chunk_period_s")))
        steps = min(want.steps, self.feed.computed_steps - self.published_steps)
        wall_s = 0.0
        if steps > 0:
            started = time.perf_counter()
            self.published_steps += steps
            self.out.publish_wire(self.feed.take(int(round(self.sim_time_s * 1e9))))
            wall_s = time.perf_counter() - started
            self.pacer.chunk_ran(steps, wall_s)
            self._chunk = ChunkStats(steps=steps, wall_s=wall_s)  # no core time: the workers step
            self._factors.chunk_done(now + wall_s, self.sim_time_s)
        short = rtf > 0 and steps < want.steps and not self.feed.complete
        # the sim time the real-time target is ahead of what went out (the pacer's cap, and the
        # computation when it is behind)
        self.lag_s = want.lag_s + (want.steps - steps) * self.dt_s * short
        if short:  # the computation is behind: go on at rtf from what is final, no catch-up burst
            self.stalls += self.phase != "stalled"
            self.reanchor(now)
        elif self.pacer.end_tick(want, now + wall_s, self.published_steps):
            self._log.warning(f"cannot keep up with real_time_factor {rtf:g} publishing the passage; "
                              f"running at the best rate, see /diagnostics")
        self.phase = "stalled" if short else "playing"

    def reanchor(self, now: float | None = None) -> None:
        self.pacer.reanchor(time.monotonic() if now is None else now, self.published_steps)

    def _fail(self, reason: str, now: float) -> None:
        """The passage stops: one line on the log and in /diagnostics (state failed), the
        recording closed without its summary; the node stays up unless exit_on_done."""
        self._failure = reason
        self.phase = "failed"
        self.paused = False  # nothing to resume: ~/resume answers false, as ~/pause does
        self.publish_diagnostics(now)  # recorded too, before the recording is closed
        self._log.error(f"train passage failed: {reason}; {self._abandon_recording()}")
        self._on_end(1)

    def _abandon_recording(self) -> str:
        """A failed passage's recording must not look complete: as `railsim simulate` leaves its
        FILE.partial, the file is closed without its MCAP summary (what was published is in it,
        `railsim recover` completes that part). What is left, said in a few words."""
        recorder = self.out.recorder
        if recorder is None:
            return "nothing recorded"
        path = recorder.paths[-1]
        try:
            recorder.flush()
        except OSError:
            pass  # a full disk: the file ends at its last whole chunk either way
        self.out.close_sinks(abandon=True)
        return f"the recording {path} is left without its summary (incomplete; `railsim recover` completes it)"

    def publish_diagnostics(self, now: float) -> None:
        feed, f = self.feed, self._factors
        ahead_s = max(0, feed.computed_steps - self.published_steps) * self.dt_s
        extra = (("passage_state", self.phase), ("ahead_s", f"{ahead_s:.6g}"),
                 ("computed_s", f"{feed.computed_steps * self.dt_s:.6g}"),
                 ("passage_end_s", f"{self.end_steps * self.dt_s:.6g}"),
                 ("groups_done", str(feed.groups_done)), ("n_groups", str(feed.n_groups)),
                 ("compute_factor", f"{feed.compute_factor(now):.6g}"), ("stalls", str(self.stalls)))
        state = {"done": "done", "failed": "failed"}.get(self.phase, "paused" if self.paused else "running")
        self.out.publish_diagnostics(NodeStatus(
            state=state, sim_time_s=self.sim_time_s, dt_s=self.dt_s,
            real_time_factor_target=float(self._p("real_time_factor")),
            real_time_factor_achieved=f.window_factor(), real_time_factor_run=f.run_factor(now, self.sim_time_s),
            lag_s=self.lag_s,
            pending_rebuild=False, chunk=self._chunk, failure=self._failure, extra=extra))

    def close(self) -> None:
        self.feed.stop()

    # --- services and parameters ----------------------------------------------------------------------

    def srv_pause(self, request, response):
        if self.paused or self.phase in ("done", "failed"):
            response.success, response.message = False, f"not running (state {self.phase})"
            return response
        self.paused = True
        self.publish_diagnostics(time.monotonic())
        response.success, response.message = True, f"paused at t = {self.sim_time_s:.6f} s"
        return response

    def srv_resume(self, request, response):
        if not self.paused:
            response.success, response.message = False, f"not paused (state {self.phase})"
            return response
        self.paused = False
        self.reanchor()
        self._factors.restart()
        response.success, response.message = True, f"resumed at t = {self.sim_time_s:.6f} s"
        return response

    @staticmethod
    def srv_unavailable(request, response):
        response.success, response.message = False, UNAVAILABLE
        return response

    @staticmethod
    def refusal(change) -> str | None:
        """A checked parameter change the passage cannot take: its physics is computing ahead."""
        if change.physical is not None:
            return ("a train passage's scenario is fixed once its groups are computing: physical parameters "
                    "are read at start-up only; restart the node")
        return None

