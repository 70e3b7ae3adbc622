"""`railsim-node`: the simulation core served on ROS 2, stepped in real-time-scaled chunks.

    railsim-node --ros-args --params-file msgs_config/node_params.yaml -p real_time_factor:=0.0

A steady-clock timer fires every `chunk_period_s`; each tick advances the simulation by
`real_time_factor` x the wall time elapsed since an anchor (no drift), capped at what fits in
one chunk period at the measured cost per step (no bursts after a stall: when the cap bites the
anchor moves to now, the node logs once that it cannot keep up and runs at its best rate). The
chunk's samples are published in order, each exactly once (MessageBuilder), then /clock and
/diagnostics. The node holds no physics (railsim_node.sim) and no message layout (messages.py).

Services (std_srvs/srv/Trigger): ~/pause, ~/resume, ~/reset (t = 0; rebuilds the Simulation if
physical parameters changed), ~/step (one chunk while paused).
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import threading
import time
from collections import deque
from datetime import datetime, timezone
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy._rclpy_pybind11 import RCLError
from std_srvs.srv import Trigger

from ..recording.qos import wait_for_acks
from ..recording.writer import COMPRESSIONS, Recorder, RecordingError
from ..sim import ParameterError, SimulationError
from .instrument_messages import build_simulation
from .messages import clock_message, scenario_yaml, stamp_ns, wire_messages
from .params import (NODE_SETTINGS, REBUILD, SCENARIO_KEYS, STARTUP_ONLY,
                     build_scenario, scenario_defaults)
from .topics import load_topic_map

NODE_NAME = "railsim_node"
WARMUP_STEPS = 1000
BUDGET_BIAS = 1.1  # chunks sized a little over the period: no idle gap when running flat out
COST_EMA = 0.5
MAX_CHUNKS_PER_TICK = 2.0  # a late tick may catch up one chunk, a stall is forgiven
RATE_WINDOW_S = 2.0
ACK_TIMEOUT_S = 5.0  # at exit, a subscriber slower than this is not waited for
BEHIND_TICKS_TO_LOG = 3  # consecutive capped chunks before "cannot keep up" is logged (not the warm-up)


def message_class(type_name: str):
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _descriptor(description: str, rng=None) -> ParameterDescriptor:
    d = ParameterDescriptor(description=description)
    if rng is not None:
        d.dynamic_typing = True  # ints (-p speed_kmh:=80) are accepted; doubles range-checked by rclpy
        d.floating_point_range = [FloatingPointRange(from_value=float(rng[0]), to_value=float(rng[1]))]
    return d


class RailsimNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._declare()
        p = self._p
        self.topic_map = load_topic_map(p("topic_map") or None)
        self._physical = {name: p(name) for name in SCENARIO_KEYS}
        scenario = build_scenario(p("scenario_file"), p("scenario_set"), self._physical)
        self._pending_rebuild = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._build(scenario)
        self._make_publishers()
        self._recorder = self._rerun = None
        self._record_count = 0
        try:
            self._open_recorder()
            self._open_rerun()
        except BaseException:
            self.close_sinks()  # a half-made start must not leave an unfinished file
            raise
        self.state = "paused" if p("start_paused") else "running"
        self.done = False
        self.exit_code = 0
        self._behind_logged = False
        self._behind_ticks = 0
        self._run_t0, self._run_sim0 = None, 0.0  # start of the current run (wall, sim), for the overall factor
        self._run_cpu0 = 0.0  # process CPU time (all threads) then: the factor per CPU second is robust to load
        self._anchor_wall = None  # set on the first tick
        self._anchor_steps = 0
        self._rates = deque()  # (wall, sim time) for the achieved factor
        self._last_chunk = dict(steps=0, wall_s=0.0, core_s=0.0)
        self._lag_s = 0.0
        self._failure = None
        for name, cb in (("pause", self._srv_pause), ("resume", self._srv_resume),
                         ("reset", self._srv_reset), ("step", self._srv_step)):
            self.create_service(Trigger, f"~/{name}", cb)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._timer = self.create_timer(p("chunk_period_s"), self._tick, clock=self._steady)
        self._publish_block(self.sim.step(0))  # the latched scenario, before any sample
        self._publish_clock()
        self._publish_diagnostics()
        self.get_logger().info(
            f"scenario {self.sim.scenario.name}: dt {self.sim.dt_s:g} s, output {self.sim.output_rate_hz:g} Hz, "
            f"fields {self.sim.field_rate_hz:g} Hz, duration {self._duration_s():g} s, real-time factor "
            f"{p('real_time_factor'):g}, {len(self._pubs)} topics"
            + (f", recording to {self._recorder.paths[0]}" if self._recorder else ""))

    # --- parameters -----------------------------------------------------------------------------

    def _declare(self) -> None:
        for s in NODE_SETTINGS:
            self._declare_one(s.name, s.default, s.description, s.range)
        p = self._p
        base = build_scenario(p("scenario_file"), p("scenario_set"), {})
        defaults = scenario_defaults(base)
        for name, (key, kind, rng, text) in SCENARIO_KEYS.items():
            self._declare_one(name, defaults[name], f"{text} (scenario key {key})", rng)

    def _declare_one(self, name, default, description, rng) -> None:
        """declare_parameter, with rclpy's range/type errors turned into one line naming the key."""
        given = self._parameter_overrides.get(name)
        if name == "rerun" and given is not None and given.value is False:
            # `-p rerun:=off` arrives as the YAML boolean false: it means the mode "off".
            self._parameter_overrides[name] = Parameter(name, value="off")
        try:
            self.declare_parameter(name, default, _descriptor(description, rng))
        except InvalidParameterValueException:
            given = self._parameter_overrides.get(name)
            value = given.value if given is not None else default
            raise ParameterError(f"parameter {name}: {value!r} is outside the allowed range "
                                 f"[{rng[0]:g}, {rng[1]:g}]") from None
        except InvalidParameterTypeException:
            given = self._parameter_overrides.get(name)
            raise ParameterError(f"parameter {name}: {given.value if given else '?'!r} has the wrong type; "
                                 f"expected {type(default).__name__}") from None

    def _p(self, name: str):
        return self.get_parameter(name).value

    def _duration_s(self) -> float:
        return float(self._physical["duration_s"])

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {}
        for prm in params:
            if prm.name in STARTUP_ONLY:
                return SetParametersResult(successful=False,
                                           reason=f"{prm.name} is read at start-up only; restart the node")
            if prm.name in SCENARIO_KEYS:
                changes[prm.name] = prm.value
            if prm.name == "chunk_period_s" and self._timer is not None:
                self._reset_timer(float(prm.value))
        if changes:
            physical = dict(self._physical, **changes)
            try:
                build_scenario(self._p("scenario_file"), self._p("scenario_set"), physical)
            except (ParameterError, ValueError) as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self._physical = physical
            rebuild = sorted(set(changes) & REBUILD)
            if rebuild:
                self._pending_rebuild = True
                self.get_logger().info(f"{', '.join(rebuild)} changed: applied at the next reset (~/reset)")
            if "duration_s" in changes and self.state == "done" and (
                    self._duration_s() == 0 or self.sim.time_s < self._duration_s() - 0.5 * self.sim.dt_s):
                self.state = "paused"
        return SetParametersResult(successful=True)

    def _reset_timer(self, period: float) -> None:
        self._timer.cancel()
        self.destroy_timer(self._timer)
        self._timer = self.create_timer(period, self._tick, clock=self._steady)

    # --- simulation, publishers, sinks ------------------------------------------------------------

    def _build(self, scenario) -> None:
        """Build the Simulation (1-3 s) and warm the kernel and the builder up, outside callbacks
        that must be fast (also: at reset after a physical parameter changed)."""
        # Wayside instruments (issue 5, ros/instrument_messages.py): with instruments_file '' this
        # is Simulation(scenario) + MessageBuilder; with a file the builder adds their topics.
        self.sim, self.builder = build_simulation(scenario, self.topic_map, self._p("instruments_file"))
        wire_messages(self.builder, self.sim.step(WARMUP_STEPS // 10))  # loads the compiled kernel
        started = time.perf_counter()
        wire_messages(self.builder, self.sim.step(WARMUP_STEPS))  # about what a chunk costs
        self._cost_per_step = (time.perf_counter() - started) / WARMUP_STEPS
        self.sim.reset()
        self.builder.reset()

    def _make_publishers(self) -> None:
        types = self.builder.topic_types()
        qos = self.builder.qos()
        self._pubs = {t: self.create_publisher(message_class(ty), t, qos[t]) for t, ty in types.items()}
        self._clock_topic = self.builder.topic_of("clock")
        self._diag_topic = self.builder.topic_of("diagnostics")

    def _open_recorder(self) -> None:
        path = self._p("record_path")
        if not path:
            return
        utc = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
        path = Path(str(path).replace("{scenario}", self.sim.scenario.name).replace("{utc}", utc))
        if self._record_count:
            path = path.with_name(f"{path.stem}_reset{self._record_count}{path.suffix or '.mcap'}")
        self._record_count += 1
        topics = [t.strip() for t in self._p("record_topics").split(",") if t.strip()] or None
        unknown = sorted(set(topics or ()) - set(self.builder.topic_types()))
        if unknown:
            raise ParameterError(f"parameter record_topics: {', '.join(unknown)} not published by this node "
                                 f"(choose from the topics in msgs_config/topics.yaml, or '' for all)")
        compression = self._p("record_compression")
        if compression not in COMPRESSIONS:
            raise ParameterError(f"parameter record_compression: {compression!r} is not one of {', '.join(COMPRESSIONS)}")
        split_mb = float(self._p("record_split_size_mb"))
        split_s = float(self._p("record_split_duration_s"))
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._recorder = Recorder(path, self.builder.topic_types(), self.builder.qos(), scenario_yaml(self.sim),
                                      topics=topics, compression=compression,
                                      split_size_bytes=int(split_mb * 1e6) if split_mb > 0 else None,
                                      split_duration_s=split_s if split_s > 0 else None,
                                      flush_interval_s=float(self._p("record_flush_interval_s")))
        except OSError as exc:
            raise ParameterError(f"parameter record_path: cannot write {path}: {exc.strerror}") from None

    def _open_rerun(self) -> None:
        mode = self._p("rerun")
        if not mode or mode == "off":
            return
        from ..viz.rerun_sink import RerunSink, parse_bind  # issue 6; ValueError on a bad mode (caught in main)
        path = self._p("rerun_path") or None
        if path is None and self._recorder is not None:  # pair it with the recording: same name, .rrd
            path = self._recorder.paths[0].with_suffix(".rrd")
        bind, port = parse_bind(self._p("rerun_bind"))
        self._rerun = RerunSink.for_mode(mode, self.sim, path=path, url=self._p("rerun_url") or None,
                                         bind=bind, port=port, scale=float(self._p("rerun_scale")),
                                         calm_frame_every=int(self._p("rerun_calm_every")))

    def close_sinks(self) -> None:
        for sink in (self._recorder, self._rerun):
            if sink is not None:
                try:
                    sink.close()
                except Exception as exc:  # closing must not hide the other sink
                    print(f"railsim-node: closing {type(sink).__name__}: {exc}", file=sys.stderr)
        self._recorder = self._rerun = None

    # --- stepping -----------------------------------------------------------------------------------

    def _steps_left(self) -> int | None:
        d = self._duration_s()
        if d <= 0:
            return None
        return max(0, int(round(d / self.sim.dt_s)) - self.sim.steps)

    def _tick(self) -> None:
        if self.state != "running":
            return
        try:
            self._tick_running()
        except RCLError:
            if self.context.ok():
                raise
            self.done = True  # SIGINT/SIGTERM shut the context down while this chunk was going out

    def _tick_running(self) -> None:
        now = time.monotonic()
        if self._anchor_wall is None:
            self._reanchor(now)
        if self._run_t0 is None:
            self._run_t0, self._run_sim0, self._run_cpu0 = now, self.sim.time_s, time.process_time()
        rtf = float(self._p("real_time_factor"))
        period = float(self._p("chunk_period_s"))
        budget = max(1, int(BUDGET_BIAS * period / self._cost_per_step))  # what fits in one period
        if rtf > 0:  # and never more than MAX_CHUNKS_PER_TICK chunks of sim time: no burst after a stall
            budget = min(budget, max(1, int(MAX_CHUNKS_PER_TICK * rtf * period / self.sim.dt_s)))
            target = self._anchor_steps + int(rtf * (now - self._anchor_wall) / self.sim.dt_s)
            want = target - self.sim.steps
            self._lag_s = max(0.0, want - budget) * self.sim.dt_s
        else:
            want, self._lag_s = budget, 0.0
        behind = rtf > 0 and want > budget
        n = min(want, budget)
        left = self._steps_left()
        if left is not None:
            n = min(n, left)
        if n > 0:
            self._run_chunk(n)
        self._behind_ticks = self._behind_ticks + 1 if behind else 0
        if behind:
            if self._behind_ticks >= BEHIND_TICKS_TO_LOG and not self._behind_logged:
                self._behind_logged = True
                self.get_logger().warning(
                    f"cannot keep up with real_time_factor {rtf:g} (about {self._cost_per_step * 1e6:.1f} us of wall "
                    f"time per {self.sim.dt_s:g} s step); running at the best rate, see /diagnostics for the achieved factor")
            self._reanchor(time.monotonic())
        if left is not None and self._steps_left() == 0 and self.state == "running":
            self._finish()

    def _reanchor(self, wall: float) -> None:
        self._anchor_wall = wall
        self._anchor_steps = self.sim.steps

    def _run_chunk(self, n: int) -> None:
        started = time.perf_counter()
        core0 = self.sim.wall_time_s
        try:
            block = self.sim.step(n)
        except SimulationError as exc:
            self._failure = str(exc)
            self.state = "failed"
            self.get_logger().error(f"simulation failed: {exc}")
            self._publish_diagnostics()
            if self._p("exit_on_done"):
                self.exit_code = 1
                self.done = True
            return
        core = self.sim.wall_time_s - core0
        self._publish_block(block)
        wall = time.perf_counter() - started
        self._cost_per_step = (1 - COST_EMA) * self._cost_per_step + COST_EMA * (wall / n)
        self._last_chunk = dict(steps=n, wall_s=wall, core_s=core,
                                newton_max=int(block.newton_iterations.max()) if len(block) else 0,
                                in_contact=bool(len(block) == 0 or block.contact_normal_force_n[-1].min() > 0))
        t = time.monotonic()
        self._rates.append((t, self.sim.time_s))
        while len(self._rates) > 2 and t - self._rates[0][0] > RATE_WINDOW_S:
            self._rates.popleft()
        self._publish_clock()
        self._publish_diagnostics()

    def _publish_block(self, block) -> None:
        pubs, rec = self._pubs, self._recorder
        entries = wire_messages(self.builder, block)  # exact wire bytes: the same go out and into the file
        if rec is None:
            for topic, data, _ in entries:
                pubs[topic].publish(data)
        else:
            for topic, data, stamp in entries:
                pubs[topic].publish(data)
                rec.write_wire(topic, data, stamp)
        if self._rerun is not None:
            self._rerun.write(block)

    def _send(self, topic: str, msg, stamp: int) -> None:
        """Publish one message and, when recording, record it: serialized once to the exact
        wire bytes, so the file holds what subscribers receive."""
        if self._recorder is None:
            self._pubs[topic].publish(msg)
            return
        data = self._recorder.serialize(topic, msg)
        self._pubs[topic].publish(data)
        self._recorder.write_wire(topic, data, stamp)

    def _publish_clock(self) -> None:
        t_ns = stamp_ns(self.sim.time_s)
        for topic in self._clock_topic:
            self._send(topic, clock_message(t_ns), t_ns)

    def run_factor(self) -> float:
        """Sim time per wall time since the node last started running (start, resume, reset)."""
        if self._run_t0 is None:
            return 0.0
        wall = time.monotonic() - self._run_t0
        return (self.sim.time_s - self._run_sim0) / wall if wall > 0 else 0.0

    def run_cpu_factor(self) -> float:
        """Sim time per CPU second of this process (all threads) since the node last started running."""
        cpu = time.process_time() - self._run_cpu0
        return (self.sim.time_s - self._run_sim0) / cpu if self._run_t0 is not None and cpu > 0 else 0.0

    def achieved_factor(self) -> float:
        if len(self._rates) < 2:
            return 0.0
        (w0, s0), (w1, s1) = self._rates[0], self._rates[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0

    def _publish_diagnostics(self) -> None:
        if not self._diag_topic:
            return
        c = self._last_chunk
        rtf = float(self._p("real_time_factor"))
        achieved = self.achieved_factor()
        st = DiagnosticStatus(name=f"{NODE_NAME}: simulation", hardware_id="railsim")
        if self.state == "failed":
            st.level, st.message = DiagnosticStatus.ERROR, f"solver failed: {self._failure}"
        elif self._lag_s > 0:
            st.level, st.message = DiagnosticStatus.WARN, "behind the real-time target; running at the best rate"
        else:
            st.level, st.message = DiagnosticStatus.OK, self.state
        values = {
            "state": self.state,
            "sim_time_s": f"{self.sim.time_s:.9f}",
            "real_time_factor_target": f"{rtf:g}",
            "real_time_factor_achieved": f"{achieved:.6g}",
            "real_time_factor_run": f"{self.run_factor():.6g}",
            "chunk_steps": str(c["steps"]),
            "chunk_sim_s": f"{c['steps'] * self.sim.dt_s:.6g}",
            "chunk_wall_s": f"{c['wall_s']:.6g}",
            "step_cost_us": f"{1e6 * c['wall_s'] / c['steps']:.4g}" if c["steps"] else "0",
            "core_step_cost_us": f"{1e6 * c['core_s'] / c['steps']:.4g}" if c["steps"] else "0",
            "lag_s": f"{self._lag_s:.6g}",
            "newton_iterations_max": str(c.get("newton_max", 0)),
            "contact": "in_contact" if c.get("in_contact", True) else "lost",
            "pending_rebuild": str(self._pending_rebuild).lower(),
        }
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        t_ns = stamp_ns(self.sim.time_s)
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = clock_message(t_ns).clock
        for topic in self._diag_topic:
            self._send(topic, msg, t_ns)

    def _finish(self) -> None:
        self.state = "done"
        self._publish_diagnostics()
        s = self.sim.summary()
        self.get_logger().info(
            f"done: {self.sim.time_s:.6f} s simulated; peak contact force {s['peak_contact_force_n'] / 1e3:.2f} kN "
            f"at {s['peak_contact_force_time_s']:.5f} s; real-time factor {self.run_factor():.6g} over the run "
            f"({self.run_cpu_factor():.6g} per CPU second) "
            f"({self.achieved_factor():.4g} over the last {RATE_WINDOW_S:g} s; core alone {s['real_time_factor']:.6g})")
        if self._p("exit_on_done"):
            self.done = True

    # --- services ---------------------------------------------------------------------------------------

    def _srv_pause(self, request, response):
        if self.state != "running":
            response.success, response.message = False, f"not running (state {self.state})"
            return response
        self.state = "paused"
        self._publish_diagnostics()
        response.success, response.message = True, f"paused at t = {self.sim.time_s:.6f} s"
        return response

    def _srv_resume(self, request, response):
        if self.state != "paused":
            response.success, response.message = False, f"not paused (state {self.state})"
            return response
        if self._steps_left() == 0:
            response.success, response.message = False, "duration_s reached; reset or raise duration_s"
            return response
        self.state = "running"
        self._reanchor(time.monotonic())
        self._rates.clear()
        self._run_t0 = None
        response.success, response.message = True, f"resumed at t = {self.sim.time_s:.6f} s"
        return response

    def _srv_step(self, request, response):
        if self.state != "paused":
            response.success, response.message = False, f"step works while paused (state {self.state})"
            return response
        rtf = float(self._p("real_time_factor"))
        period = float(self._p("chunk_period_s"))
        n = int(round(rtf * period / self.sim.dt_s)) if rtf > 0 else int(period / self._cost_per_step)
        left = self._steps_left()
        n = max(1, n if left is None else min(n, left))
        if left == 0:
            response.success, response.message = False, "duration_s reached; reset or raise duration_s"
            return response
        self._run_chunk(n)
        response.success = self.state == "paused"
        response.message = f"stepped {n} steps to t = {self.sim.time_s:.6f} s" if response.success else str(self._failure)
        return response

    def _srv_reset(self, request, response):
        was = self.state
        rebuilt = ""
        try:
            if self._pending_rebuild:
                scenario = build_scenario(self._p("scenario_file"), self._p("scenario_set"), self._physical)
                self.close_sinks()
                self._build(scenario)
                self._make_publishers_if_needed()
                self._open_recorder()
                self._open_rerun()
                self._pending_rebuild = False
                rebuilt = " (simulation rebuilt with the new parameters)"
            else:
                self.sim.reset()
                self.builder.reset()
                if self._recorder is not None:  # sim time restarts at 0: a new file keeps each one in order
                    self._recorder.close()
                    self._recorder = None
                    self._open_recorder()
        except (ParameterError, ValueError, OSError) as exc:
            response.success, response.message = False, f"reset failed: {exc}"
            return response
        self._failure = None
        self.state = "paused" if was in ("paused", "done", "failed") else "running"
        self._reanchor(time.monotonic())
        self._rates.clear()
        self._run_t0 = None
        self._publish_block(self.sim.step(0))  # the scenario again
        self._publish_clock()
        self._publish_diagnostics()
        response.success, response.message = True, f"reset to t = 0, {self.state}{rebuilt}"
        return response

    def _make_publishers_if_needed(self) -> None:
        """After a rebuild the topic set may change (observed sleepers): add the new ones."""
        qos = self.builder.qos()
        for t, ty in self.builder.topic_types().items():
            if t not in self._pubs:
                self._pubs[t] = self.create_publisher(message_class(ty), t, qos[t])


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def main(args=None, exit_fast: bool = True) -> int:
    """The `railsim-node` console script. With exit_fast (the default) the process ends with
    os._exit once the sinks are closed and ROS is shut down: the interpreter's own teardown takes
    about a second here, which would break the "stop within 1 s" promise."""
    code = _run(args)
    if exit_fast:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _ignore(signum, frame) -> None:
    pass


def _run(args) -> int:
    # rclpy's own handler stops the node on SIGINT as on SIGTERM (it shuts the context down; the
    # loop and the callbacks end, and the sinks close on the normal path) and then calls the
    # Python handler it found. Python's default one raised KeyboardInterrupt wherever the main
    # thread was: once in the middle of a message in the MCAP writer, and the file closed after it
    # had a broken chunk. So that handler does nothing here; installed before rclpy.init, which
    # keeps it as the one to call.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _ignore)
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = RailsimNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.done:
            executor.spin_once(timeout_sec=0.1)
        code = node.exit_code
        if rclpy.ok():  # ran to duration_s: reliable subscribers get the last chunk before we go
            wait_for_acks(node.publishers, ACK_TIMEOUT_S)
    except ExternalShutdownException:
        code = node.exit_code if node is not None else 0
    except RCLError:
        if rclpy.ok():
            raise
        code = node.exit_code if node is not None else 0  # shut down by a signal mid-callback
    except (ParameterError, ParameterException, ValueError, RecordingError) as exc:
        print(f"railsim-node: error: {_one_line(exc)}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.close_sinks()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
