"""`railsim-node`: the simulation core served on ROS 2, stepped in real-time-scaled chunks.

    railsim-node --ros-args --params-file msgs_config/node_params.yaml -p real_time_factor:=0.0

A steady-clock timer fires every `chunk_period_s`; each tick runs the steps the Pacer (pacer.py)
plans for `real_time_factor`. The chunk's samples are published in order, each exactly once
(MessageBuilder), then /clock and /diagnostics (diagnostics.py); the recording and the 3D view
get the same bytes (node_outputs.py). The node holds no physics (railsim_node.sim), no message
layout (messages.py) and no parameter list (params.py, declared by node_parameters.py).

Services (std_srvs/srv/Trigger): ~/pause, ~/resume, ~/reset (t = 0; rebuilds the Simulation if
physical parameters changed), ~/step (one chunk while paused).

A train (`train.layout: train`) is played as its passage instead (passage_player.py: the groups
computed ahead on worker processes, the offline recording's messages paced by the same Pacer).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy._rclpy_pybind11 import RCLError
from std_srvs.srv import Trigger

from ..recording.qos import ACK_SLICE_S, wait_for_acks
from ..recording.writer import RecordingError
from ..sim import ParameterError, SimulationError
from ..viz.allocator import configure_rerun_allocator
from .diagnostics import ChunkStats, NodeStatus
from .instrument_messages import build_simulation
from .messages import wire_messages
from .node_parameters import (check_change, check_overrides, check_params_files, declare_parameters,
                              request_reason)
from .node_outputs import NodeOutputs, OutputError, SinkSettings
from .pacer import RATE_WINDOW_S, FactorMeter, Pacer
from .params import SCENARIO_KEYS, build_scenario
from .passage_player import PassagePlayer, plays_passage
from .topics import load_topic_map

NODE_NAME = "railsim_node"
WARMUP_STEPS = 1000


class RailsimNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        declare_parameters(self)
        check_overrides(self._parameter_overrides, self._parameters)
        p = self._p
        self.topic_map = load_topic_map(p("topic_map") or None)
        self._physical = {name: p(name) for name in SCENARIO_KEYS}
        scenario = build_scenario(p("scenario_file"), p("scenario_set"), self._physical)
        self._pending_rebuild = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.done = False
        self.exit_code = 0
        self.player: PassagePlayer | None = None
        if plays_passage(scenario):
            self._start_passage(scenario)
            return
        cost_per_step_s = self._build(scenario)
        self.pacer = Pacer(self.sim.dt_s, cost_per_step_s)
        self.out = NodeOutputs(SinkSettings.from_parameters(p), self.builder, self.create_publisher,
                               warn=self.get_logger().warning)
        self.out.open_sinks(self.sim)  # a failure leaves no file behind
        self.state = "paused" if p("start_paused") else "running"
        self._factors = FactorMeter()
        self._last_chunk = ChunkStats()
        self._failure = None
        for name, cb in (("pause", self._srv_pause), ("resume", self._srv_resume),
                         ("reset", self._srv_reset), ("step", self._srv_step)):
            self.create_service(Trigger, f"~/{name}", cb)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._timer = self.create_timer(p("chunk_period_s"), self._tick, clock=self._steady)
        self.out.publish_block(self.sim.step(0))  # the latched scenario, before any sample
        self.out.publish_clock(self.sim.time_s)
        self._publish_diagnostics()
        recorder = self.out.recorder
        self.get_logger().info(
            f"scenario {self.sim.scenario.name}: dt {self.sim.dt_s:g} s, output {self.sim.output_rate_hz:g} Hz, "
            f"fields {self.sim.field_rate_hz:g} Hz, duration {self._duration_s():g} s, real-time factor "
            f"{p('real_time_factor'):g}, {len(self.out.pubs)} topics"
            + (f", recording to {recorder.paths[0]}" if recorder else "")
            + (f", view to {self.out.rerun.path}" if self.out.rerun is not None and self.out.rerun.path else ""))

    def _start_passage(self, scenario) -> None:
        """A train: the node plays its passage (passage_player.py) instead of stepping one window."""
        self.player = PassagePlayer.for_node(self, scenario, self.topic_map, self._passage_ended)
        self.out = self.player.out
        for name, cb in (("pause", self.player.srv_pause), ("resume", self.player.srv_resume),
                         ("reset", self.player.srv_unavailable), ("step", self.player.srv_unavailable)):
            self.create_service(Trigger, f"~/{name}", cb)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._timer = self.create_timer(self._p("chunk_period_s"), self._tick, clock=self._steady)

    def _passage_ended(self, code: int) -> None:
        """Done or failed: as a run's end or solver failure, the node exits only with exit_on_done."""
        self.exit_code = code
        if self._p("exit_on_done"):
            self.done = True

    # --- parameters -----------------------------------------------------------------------------

    def _p(self, name: str):
        return self.get_parameter(name).value

    def _duration_s(self) -> float:
        return float(self._physical["duration_s"])

    def set_parameters_atomically(self, parameter_list):
        """rclpy answers an undeclared name with "undeclared parameter(s): []" and a wrong type
        without the name; this names them."""
        reason = request_reason(parameter_list, self)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return super().set_parameters_atomically(parameter_list)

    def _on_set_parameters(self, params) -> SetParametersResult:
        change = check_change(params, self._physical, self._p("scenario_file"), self._p("scenario_set"))
        reason = change.reason or (self.player.refusal(change) if self.player is not None else None)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        if change.chunk_period_s is not None:
            self._reset_timer(change.chunk_period_s)
        if self.player is not None:
            if change.real_time_factor is not None:
                self.player.reanchor()
            return SetParametersResult(successful=True)
        if change.real_time_factor is not None:  # the new target counts from now
            self.pacer.reanchor(time.monotonic(), self.sim.steps)
        if change.physical is not None:
            self._physical = change.physical
            if change.rebuild:
                self._pending_rebuild = True
                self.get_logger().info(f"{', '.join(change.rebuild)} changed: applied at the next reset (~/reset)")
            if self.state == "done" and (self._duration_s() == 0
                                         or self.sim.time_s < self._duration_s() - 0.5 * self.sim.dt_s):
                self.state = "paused"  # a larger duration_s: there is more to run
        return SetParametersResult(successful=True)

    def _reset_timer(self, period: float) -> None:
        self._timer.cancel()
        self.destroy_timer(self._timer)
        self._timer = self.create_timer(period, self._tick, clock=self._steady)

    # --- simulation -------------------------------------------------------------------------------

    def _build(self, scenario) -> float:
        """Build the Simulation (1-3 s) and warm the kernel and the builder up, outside callbacks
        that must be fast (also: at reset after a physical parameter changed). Returns the
        measured wall time of a step with its messages, s."""
        # Wayside instruments (ros/instrument_messages.py): with instruments_file '' this is
        # Simulation(scenario) + MessageBuilder; with a file the builder adds their topics.
        self.sim, self.builder = build_simulation(scenario, self.topic_map, self._p("instruments_file"))
        wire_messages(self.builder, self.sim.step(WARMUP_STEPS // 10))  # loads the compiled kernel
        started = time.perf_counter()
        wire_messages(self.builder, self.sim.step(WARMUP_STEPS))  # about what a chunk costs
        cost_per_step_s = (time.perf_counter() - started) / WARMUP_STEPS
        self.sim.reset()
        self.builder.reset()
        return cost_per_step_s

    # --- stepping -----------------------------------------------------------------------------------

    def _steps_left(self) -> int | None:
        d = self._duration_s()
        if d <= 0:
            return None
        return max(0, int(round(d / self.sim.dt_s)) - self.sim.steps)

    def _tick(self) -> None:
        if self.player is None and self.state != "running":
            return
        try:
            if self.player is not None:
                self.player.tick(time.monotonic())
            else:
                self._tick_running()
        except RCLError:
            if self.context.ok():
                raise
            self.done = True  # SIGINT/SIGTERM shut the context down while this chunk was going out
        except OutputError as exc:
            self._output_failed(exc)

    def _output_failed(self, exc: OutputError) -> None:
        """A file could not be written (a full disk): the outputs are closed (NodeOutputs), the run
        ends with a non-zero exit whatever exit_on_done says: what follows would not be recorded."""
        if self.player is not None:
            self.get_logger().error(f"{exc}; stopping (what was written before is kept)")
            self.exit_code, self.done = 1, True
            return
        self._failure = str(exc)
        self.state = "failed"
        self.get_logger().error(f"{exc}; stopping (what was written before is kept; `railsim recover` "
                                f"completes a recording left without its summary)")
        self._publish_diagnostics()
        self.exit_code = 1
        self.done = True

    def _tick_running(self) -> None:
        now = time.monotonic()
        self._factors.running(now, time.process_time(), self.sim.time_s)
        rtf = float(self._p("real_time_factor"))
        left = self._steps_left()
        plan = self.pacer.plan(now, self.sim.steps, rtf, float(self._p("chunk_period_s")), left)
        if plan.steps > 0:
            self._run_chunk(plan.steps)
        if self.pacer.end_tick(plan, time.monotonic(), self.sim.steps):
            self.get_logger().warning(
                f"cannot keep up with real_time_factor {rtf:g} (about {self.pacer.cost_per_step_s * 1e6:.1f} us of "
                f"wall time per {self.sim.dt_s:g} s step); running at the best rate, see /diagnostics for the "
                f"achieved factor")
        if left is not None and self._steps_left() == 0 and self.state == "running":
            self._finish()

    def _run_chunk(self, n: int) -> None:
        started = time.perf_counter()
        core0 = self.sim.wall_time_s
        try:
            block = self.sim.step(n)
        except SimulationError as exc:
            self.out.publish_block(exc.block)  # what was computed before the failure
            self.out.publish_clock(self.sim.time_s)
            self._failure = str(exc)
            self.state = "failed"
            self.get_logger().error(f"simulation failed: {exc}")
            self._publish_diagnostics()
            if self._p("exit_on_done"):
                self.exit_code = 1
                self.done = True
            return
        core = self.sim.wall_time_s - core0
        self.out.publish_block(block)
        wall = time.perf_counter() - started
        self.pacer.chunk_ran(n, wall)
        self._last_chunk = ChunkStats(
            steps=n, wall_s=wall, core_s=core,
            newton_iterations_max=int(block.newton_iterations.max()) if len(block) else 0,
            in_contact=bool(len(block) == 0 or block.contact_normal_force_n[-1].min() > 0))
        self._factors.chunk_done(time.monotonic(), self.sim.time_s)
        self.out.publish_clock(self.sim.time_s)
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        t, f = self.sim.time_s, self._factors
        self.out.publish_diagnostics(NodeStatus(
            state=self.state, sim_time_s=t, dt_s=self.sim.dt_s,
            real_time_factor_target=float(self._p("real_time_factor")), real_time_factor_achieved=f.window_factor(),
            real_time_factor_run=f.run_factor(time.monotonic(), t), lag_s=self.pacer.lag_s,
            pending_rebuild=self._pending_rebuild, chunk=self._last_chunk, failure=self._failure))

    def _finish(self) -> None:
        self.state = "done"
        self._publish_diagnostics()
        s, f, t = self.sim.summary(), self._factors, self.sim.time_s
        self.get_logger().info(
            f"done: {t:.6f} s simulated; peak contact force {s['peak_contact_force_n'] / 1e3:.2f} kN at "
            f"{s['peak_contact_force_time_s']:.5f} s; real-time factor {f.run_factor(time.monotonic(), t):.6g} "
            f"over the run "
            f"({f.run_cpu_factor(time.process_time(), t):.6g} per CPU second) "
            f"({f.window_factor():.4g} over the last {RATE_WINDOW_S:g} s; core alone {s['real_time_factor']:.6g})")
        if self._p("exit_on_done"):
            self.done = True

    def _restart_run(self) -> None:
        """The pacing and the factors count from now (resume, reset)."""
        self.pacer.reanchor(time.monotonic(), self.sim.steps)
        self._factors.restart()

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
        self._restart_run()
        response.success, response.message = True, f"resumed at t = {self.sim.time_s:.6f} s"
        return response

    def _srv_step(self, request, response):
        if self.state != "paused":
            response.success, response.message = False, f"step works while paused (state {self.state})"
            return response
        n = self.pacer.step_chunk(float(self._p("real_time_factor")), float(self._p("chunk_period_s")))
        left = self._steps_left()
        n = max(1, n if left is None else min(n, left))
        if left == 0:
            response.success, response.message = False, "duration_s reached; reset or raise duration_s"
            return response
        try:
            self._run_chunk(n)
        except OutputError as exc:
            self._output_failed(exc)
        response.success = self.state == "paused"
        response.message = f"stepped {n} steps to t = {self.sim.time_s:.6f} s" if response.success else str(self._failure)
        return response

    def _srv_reset(self, request, response):
        was = self.state
        rebuilt = ""
        try:
            if self._pending_rebuild:
                scenario = build_scenario(self._p("scenario_file"), self._p("scenario_set"), self._physical)
                self.out.close_sinks()  # before the rebuild: the old run's files are complete
                cost_per_step_s = self._build(scenario)
                # the same pacer: "cannot keep up" is still said once in the node's life
                self.pacer.dt_s, self.pacer.cost_per_step_s = self.sim.dt_s, cost_per_step_s
                self.out.rebuilt(self.builder)
                self.out.open_sinks(self.sim)
                self._pending_rebuild = False
                rebuilt = " (simulation rebuilt with the new parameters)"
            else:
                self.sim.reset()
                self.builder.reset()
                self.out.restart(self.sim)
        except OutputError as exc:
            self._output_failed(exc)
            response.success, response.message = False, f"reset failed: {exc}"
            return response
        except (ParameterError, ValueError, OSError) as exc:
            response.success, response.message = False, f"reset failed: {exc}"
            return response
        self._failure = None
        self.state = "paused" if was in ("paused", "done", "failed") else "running"
        self._restart_run()
        self.out.publish_block(self.sim.step(0))  # the scenario again
        self.out.publish_clock(self.sim.time_s)
        self._publish_diagnostics()
        files = ", ".join(str(f) for f in self.out.paths())
        response.success, response.message = True, f"reset to t = 0, {self.state}{rebuilt}" + (
            f"; writing {files}" if files else "")
        return response


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def main(args=None, exit_fast: bool = True) -> int:
    """The `railsim-node` console script. With exit_fast (the default) the process ends with
    os._exit once the sinks are closed and ROS is shut down: the interpreter's own teardown takes
    about a second here, which would break the "stop within 1 s" promise."""
    configure_rerun_allocator()
    code = _run(args)
    if exit_fast:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _ignore(signum, frame) -> None:
    pass


def _wait_for_acks(node: RailsimNode) -> None:
    """What a subscriber slower than exit_ack_timeout_s has not acknowledged goes with the node's
    writers: say which topics, rather than let it go unnoticed. A wait longer than a moment is
    announced (a node that does not exit says why) and ends at a signal."""
    timeout_s = node.get_parameter("exit_ack_timeout_s").value
    publishers = {pub.topic_name: pub for pub in node.publishers}
    late = wait_for_acks(publishers, min(timeout_s, ACK_SLICE_S))
    if late and timeout_s > ACK_SLICE_S:
        node.get_logger().info(f"waiting up to {timeout_s:g} s (exit_ack_timeout_s) for reliable subscribers of "
                               f"{', '.join(late)} to acknowledge the last messages")
        late = wait_for_acks({t: publishers[t] for t in late}, timeout_s - ACK_SLICE_S, rclpy.ok)
    if late and not rclpy.ok():
        node.get_logger().warning(f"stopped while reliable subscribers had not acknowledged the last messages "
                                  f"of {', '.join(late)}: they may miss them")
    elif late:
        node.get_logger().warning(
            f"reliable subscribers had not acknowledged the last messages of {', '.join(late)} within "
            f"exit_ack_timeout_s = {timeout_s:g} s: they may miss them (a larger exit_ack_timeout_s waits longer)")


def _run(args) -> int:
    # rclpy's own handler stops the node on SIGINT as on SIGTERM (it shuts the context down; the
    # loop and the callbacks end, and the sinks close on the normal path) and then calls the
    # Python handler it found. Python's default one raised KeyboardInterrupt wherever the main
    # thread was: once in the middle of a message in the MCAP writer, and the file closed after it
    # had a broken chunk. So that handler does nothing here; installed before rclpy.init, which
    # keeps it as the one to call.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _ignore)
    try:
        check_params_files(sys.argv[1:] if args is None else args)
    except ParameterError as exc:
        print(f"railsim-node: error: {exc}", file=sys.stderr)
        return 2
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
            _wait_for_acks(node)
    except ExternalShutdownException:
        code = node.exit_code if node is not None else 0
    except RCLError:
        if rclpy.ok():
            raise
        code = node.exit_code if node is not None else 0  # shut down by a signal mid-callback
    except (ParameterError, ParameterException, ValueError, RecordingError) as exc:
        print(f"railsim-node: error: {_one_line(exc)}", file=sys.stderr)
        code = 2
    except OutputError as exc:  # e.g. a full disk before the first chunk
        print(f"railsim-node: error: {exc}", file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            if node.player is not None:
                node.player.close()
            try:
                node.out.close_sinks()
            except OutputError as exc:
                print(f"railsim-node: error: {exc}", file=sys.stderr)
                code = code or 1
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
