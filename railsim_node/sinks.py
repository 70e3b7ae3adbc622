"""Where sample blocks go besides memory, and the run loop that feeds them: the one module that
composes the layers (sim -> ros messages -> recording, sim -> viz) for offline runs.

A sink is built from the running `Simulation` (for the scenario and the static geometry), then gets
every `SampleBlock` in order, then is closed. It must not hold the simulation's arrays beyond
`write` (they are fresh per block, but a sink that keeps them keeps memory).

    sinks = open_sinks(sim, mcap=Path("run.mcap"), rrd=None, instruments=iset)
    summary = execute(sim, sinks, instruments=iset)

The layers below know nothing of each other's sinks: recording/ writes MCAP from topic names, type
names and wire bytes; ros/ maps the core's arrays onto ROS messages; viz/ draws them. Only this
module (and the node, its live counterpart) joins them. ros/ and viz/ are imported where they are
used, so a run without --mcap or --rrd loads neither the ROS message packages nor rerun."""

from __future__ import annotations

import signal
import threading
from pathlib import Path
from typing import Callable, Protocol

from .errors import RailsimError
from .recording.writer import Recorder
from .sim import SampleBlock, Simulation, SimulationError, scenario_to_yaml

CHUNK_STEPS = 20000
# /diagnostics holds the live node's wall-clock figures: not written offline.
OFFLINE_SKIPPED = ("diagnostic_msgs/msg/DiagnosticArray",)


class Sink(Protocol):
    def write(self, block: SampleBlock) -> None: ...

    def close(self) -> None: ...


class DeferredSignals:
    """SIGINT and SIGTERM during an offline run: noted here and acted on by `execute` between two
    blocks, never inside a write (a KeyboardInterrupt raised in the middle of the MCAP writer left
    a chunk half written, and closing the file then wrote a summary over it).

        with DeferredSignals() as stop:
            execute(sim, sinks, stop=stop)

    A second signal is not deferred: the previous handlers come back and get it (Ctrl-C twice
    aborts, as a stuck run must be stoppable). Outside the main thread (signals cannot be handled
    there) it installs nothing."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received: int | None = None
        self._old: dict = {}

    def __bool__(self) -> bool:
        return self.received is not None

    def _note(self, signum, _frame) -> None:
        if self.received is not None:  # a second signal: the user insists (or the run is stuck)
            self._restore()
            signal.raise_signal(signum)  # the previous handler: KeyboardInterrupt, or SIGTERM's end
            return
        self.received = signum

    def __enter__(self) -> "DeferredSignals":
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._note) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc) -> bool:
        self._restore()
        return False

    def _restore(self) -> None:
        for s, old in self._old.items():
            signal.signal(s, old)
        self._old = {}


class SinkWriteError(RailsimError, OSError):
    """An output that could not be written (e.g. a full disk); `filename` names the file."""

    def __init__(self, path, exc: OSError):
        super().__init__(exc.errno, exc.strerror or str(exc), str(path))


class _RecordingSink:
    """What the MCAP sinks share: the Recorder in `self.recorder`, its files, and write errors
    raised as SinkWriteError naming the file."""

    recorder: Recorder

    @property
    def paths(self) -> list[Path]:
        return self.recorder.paths

    def _guard(self, fn) -> None:
        try:
            fn()
        except OSError as exc:
            raise SinkWriteError(self.recorder.paths[-1], exc) from exc

    def close(self) -> None:
        try:
            self.recorder.close()
        except OSError as exc:
            self.abandon()
            raise SinkWriteError(self.recorder.paths[-1], exc) from exc

    def abandon(self) -> None:
        """Close the file as it is on disk: its flushed chunks, no summary (`railsim recover`)."""
        self.recorder.abandon()


class McapSink(_RecordingSink):
    """`railsim simulate --mcap FILE`: the recording the node would make, written offline.

    The messages are the node's own (`railsim_node.ros.messages.MessageBuilder`, same topic map,
    same QoS), serialized with `rclpy.serialization.serialize_message`, so the file holds the bytes
    a subscriber of the live node receives. /clock is written once per block at the block's end
    time (the node publishes it once per chunk); /diagnostics is not written offline.

    Signals are `execute`'s business (DeferredSignals): a signal never lands inside a write. A write
    that fails (a full disk) raises SinkWriteError naming the file; `abandon()` then closes the file
    without a summary, so it holds its flushed chunks for `railsim recover`, never a summary that
    lies about what it holds."""

    def __init__(self, path: str | Path, sim: Simulation, *, topic_map=None, builder=None, **recorder_options):
        """builder: a MessageBuilder-like object to record instead of the core's own (e.g. the one
        with the wayside instruments, railsim_node.ros.instrument_messages.recording_builder)."""
        from .ros.messages import MessageBuilder, clock_message, wire_messages
        from .ros.topics import load_topic_map

        self.sim = sim
        self._clock_message = clock_message
        self._wire_messages = wire_messages
        self.builder = builder if builder is not None else MessageBuilder(
            sim, topic_map if topic_map is not None else load_topic_map())
        skipped = set(self.builder.topic_of("diagnostics"))  # the node's own: not written offline
        types = {t: ty for t, ty in self.builder.topic_types().items()
                 if not (t in skipped and ty in OFFLINE_SKIPPED)}
        self._clock_topic = next((t for t, ty in types.items() if ty == "rosgraph_msgs/msg/Clock"), None)
        self.recorder = Recorder(path, types, self.builder.qos(), scenario_to_yaml(sim.scenario),
                                 **recorder_options)

    def write(self, block: SampleBlock) -> None:
        self._guard(lambda: self._write(block))

    def _write(self, block: SampleBlock) -> None:
        rec = self.recorder
        for topic, data, stamp in self._wire_messages(self.builder, block):
            rec.write_wire(topic, data, stamp)
        if self._clock_topic is not None and len(block):
            t_ns = int(round(self.sim.time_s * 1e9))
            rec.write(self._clock_topic, self._clock_message(t_ns), t_ns)


def open_sinks(sim: Simulation, *, mcap: Path | None = None, rrd: Path | None = None, scene_settings=None,
               instruments=None) -> list[Sink]:
    """The sinks of one offline run: an MCAP recording (with the instruments' topics when
    `instruments`, an InstrumentSet, is given; without a recording the set is still a sink, for
    its detector) and a rerun .rrd file drawn with `scene_settings` (a viz SceneSettings)."""
    sinks: list[Sink] = []
    try:
        if mcap:
            builder = None
            if instruments is not None:
                from .ros.instrument_messages import recording_builder
                builder = recording_builder(sim, instruments)
            sinks.append(McapSink(mcap, sim, builder=builder))
        elif instruments is not None:
            sinks.append(instruments)
        if rrd:
            from .viz.rerun_sink import RerunSink
            sinks.append(RerunSink(rrd, sim, settings=scene_settings))
    except BaseException:
        # One output cannot be opened: the files opened before it were made just now (give
        # temporary names, see commands/outputs.py): closed and removed, nothing left half made.
        for sink in sinks:
            if isinstance(sink, McapSink):
                sink.abandon()
                for path in sink.paths:
                    Path(path).unlink(missing_ok=True)
        raise
    return sinks


def execute(sim: Simulation, sinks: list[Sink], *, progress: Callable[[int, int], None] | None = None,
            instruments=None, stop=None) -> dict:
    """Run to solver.duration_s through the sinks (closed at the end); the summary.

    Stops early, between two blocks, when `stop` (e.g. a DeferredSignals) turns true: the summary
    then has "interrupted" (the signal number). After a solver failure it has "error" and
    "failed_at_s" (the last good step's sim time); the sinks get the failing block's samples up to
    that step, and every block is written and closed.
    A sink that cannot write (SinkWriteError, e.g. a full disk) ends the run: the other sinks are
    closed, the failing one is abandoned (see McapSink.abandon), and the error is raised.
    progress(steps done, total steps) is called after every block."""
    try:
        failure = _run_blocks(sim, sinks, progress, stop)
    except OSError as exc:  # SinkWriteError, or the rerun sink's OSError naming its file
        _close_all(sinks, failed=exc.filename)
        raise
    _close_all(sinks)
    summary = sim.summary()
    if instruments is not None:
        summary["instruments"] = instruments.summary()
    if failure is not None:
        summary["error"] = str(failure)
        summary["failed_at_s"] = failure.time_s
    if stop:
        summary["interrupted"] = int(stop.received) if hasattr(stop, "received") else True
    return summary


def _run_blocks(sim: Simulation, sinks: list[Sink], progress, stop) -> SimulationError | None:
    """Step to solver.duration_s, every block to every sink; the solver's failure, if any, after
    the failing call's samples up to the last good step went to the sinks too."""
    total = int(round(sim.scenario.solver.duration_s / sim.dt_s))
    try:
        while sim.steps < total and not stop:
            block = sim.step(min(CHUNK_STEPS, total - sim.steps))
            for sink in sinks:
                sink.write(block)
            if progress is not None:
                progress(sim.steps, total)
    except SimulationError as exc:
        for sink in sinks:
            sink.write(exc.block)
        return exc
    return None


def _close_all(sinks: list[Sink], failed: str | None = None) -> None:
    """Close every sink; the one writing the file `failed` is abandoned (closed without a summary,
    see McapSink.abandon) when it can be. The first write error of a close is raised after every
    sink had its turn, unless a write error is already on its way (`failed`)."""
    error = None
    for sink in sinks:
        paths = [str(p) for p in getattr(sink, "paths", [getattr(sink, "path", None)]) if p is not None]
        try:
            if failed is not None and str(failed) in paths and hasattr(sink, "abandon"):
                sink.abandon()
            else:
                sink.close()
        except OSError as exc:
            error = error or exc
    if error is not None and failed is None:
        raise error


class PassageMcapSink(_RecordingSink):
    """`railsim simulate --mcap FILE` of a train passage (railsim_node.passage): the messages of
    railsim_node.ros.passage_messages.PassageMessages (the site's topics, the detector, the latched
    scenario and ground truth, /clock), the bytes the node publishes when it plays the passage;
    the ground-truth CSV is also the attachment `ground_truth.csv`. Built once the passage's
    InstrumentSet exists (after the first group); `write` takes each group's newly final block
    and the readings the passage made of it, in order."""

    def __init__(self, path: Path, scenario, iset, truth_csv: str, **recorder_options):
        from .ros.passage_messages import TRUTH_ATTACHMENT, PassageMessages

        self.iset = iset
        self.messages = PassageMessages(scenario, iset.config, truth_csv)
        self.recorder = Recorder(path, self.messages.topic_types(), self.messages.qos(),
                                 self.messages.scenario_yaml,
                                 attachments={TRUTH_ATTACHMENT: (truth_csv.encode(), "text/csv")}, **recorder_options)
        self._guard(lambda: self._write_all(self.messages.latched()))

    def write(self, block, readings: dict) -> None:
        """block: a passage.ProbeBlock (its probe_time_s); readings: the set's output of it."""
        self._guard(lambda: self._write_all(self.messages.group(self.iset, block, readings)))

    def _write_all(self, msgs) -> None:
        for topic, data, stamp in msgs:
            self.recorder.write_wire(topic, data, stamp)

    def close(self) -> None:
        """The passage's end on /clock, then the file's summary."""
        self._guard(lambda: self._write_all(self.messages.end()))
        super().close()
