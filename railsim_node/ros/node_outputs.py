"""Everything the node sends: its publishers, the MCAP recording and the rerun 3D view (opened
from the start-up parameters), all fed the same exact wire bytes."""

from __future__ import annotations

import glob
import os
import socket
from contextlib import contextmanager
from dataclasses import dataclass, fields
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable
from urllib.parse import urlsplit

from ..errors import RailsimError
from ..recording.schemas import message_class
from ..recording.writer import COMPRESSIONS, Recorder
from ..sim import ParameterError
from .diagnostics import NodeStatus, diagnostic_array
from .messages import clock_message, scenario_yaml, stamp_ns, wire_messages

CONNECT_TIMEOUT_S = 1.0  # rerun=connect: how long the start waits to see a viewer listen
# rerun=save alone (no viewer waits for the picture): the view is logged in batches of this many
# track snapshots (0.5 s of sim time at the default 2 kHz), each batch one rerun chunk per entity.
# rerun-sdk 0.41's file sink keeps every chunk's entry of the .rrd footer in memory until the file
# is closed, and the allocator keeps more per chunk besides: the node's memory grows with the
# number of chunks, not with the data (docs/performance.md, "Memory over a long run"). Fewer,
# larger batches cost a fixed amount instead (the pending snapshots, about 5 MB). The live modes
# keep the sink's small default batches, which a viewer shows with less delay.
SAVE_BATCH_FRAMES = 1000
# The recording's MCAP chunks (uncompressed bytes). The writer keeps each chunk's index (packed,
# about 0.4 kB with the node's channels: recording/chunk_indexes.py) for the summary until the
# file is closed: 4 MiB chunks keep a quarter of the 1 MiB default's. A SIGKILL still loses at
# most record_flush_interval_s.
RECORD_CHUNK_BYTES = 4 << 20


@dataclass(frozen=True)
class SinkSettings:
    """The start-up-only parameters of the sinks (ros/params.py describes them)."""
    record_path: str
    record_topics: str
    record_compression: str
    record_split_size_mb: float
    record_split_duration_s: float
    record_flush_interval_s: float
    rerun: str
    rerun_path: str
    rerun_url: str
    rerun_bind: str
    rerun_scale: float
    rerun_calm_every: int

    @classmethod
    def from_parameters(cls, value: Callable[[str], object]) -> "SinkSettings":
        return cls(**{f.name: value(f.name) for f in fields(cls)})


class NodeOutputs:
    """The publishers of the builder's topics, and the recording and the view of the current run
    (either may be absent; `open_sinks` opens them)."""

    def __init__(self, settings: SinkSettings, builder, create_publisher: Callable,
                 warn: Callable[[str], None] = print):
        self.settings = settings
        self.pubs: dict = {}
        self._create_publisher = create_publisher  # Node.create_publisher
        self.recorder: Recorder | None = None
        self.rerun = None  # viz.rerun_sink.RerunSink, imported only when the view is on
        self._run_count = 0  # runs opened so far: a reset's files get a _resetN name
        self._base_mcap: Path | None = None  # the first run's recording, record_path filled in
        self._base_rrd: Path | None = None  # the first run's .rrd when rerun picked its name
        self._connect_checked: bool | None = None  # rerun=connect: did a viewer listen at start
        self._view_base: Path | None = None  # a split view's name before its _<i>; None: it does not split
        self._view_files = 0  # the recording's files the view has followed so far
        self._warn = warn
        self.rebuilt(builder)

    def rebuilt(self, builder) -> None:
        """A new MessageBuilder: its topic set may have grown (observed sleepers), add those."""
        self.builder = builder
        qos = builder.qos()
        for topic, type_name in builder.topic_types().items():
            if topic not in self.pubs:
                self.pubs[topic] = self._create_publisher(message_class(type_name), topic, qos[topic])
        self._clock_topics = builder.topic_of("clock")
        self._diagnostics_topics = builder.topic_of("diagnostics")

    def open_sinks(self, sim, attachments=()) -> None:
        """Open the recording and the view of a new run. Every file is checked first (none is
        replaced, each can be made); then both are opened, and if either still fails the files
        this call made are removed: a failed start leaves the directory as it was. `sim` gives the
        scenario (only its `.scenario` is read while the view is off); `attachments` go into the
        recording (Recorder's name -> (bytes, media type))."""
        topics = self._checked_record_options()
        modes = self._checked_rerun_modes()
        run = self._run_count
        mcap, rrd = self._run_paths(sim, run, "save" in modes)
        while run and any(_taken(p) for p in (mcap, rrd) if p is not None):
            run += 1  # a reset's files: the next _resetN that replaces nothing
            mcap, rrd = self._run_paths(sim, run, "save" in modes)
        view_splits = self._view_splits(modes, mcap, rrd)
        for param, path in (("record_path", mcap), ("rerun_path", rrd)):
            if path is not None:
                check_new_file(param, path, splits=self._splitting if param == "record_path" else view_splits)
        self._view_base = rrd if view_splits and self.settings.rerun_path else None
        if view_splits and self._view_base is not None:
            rrd = _split_name(rrd, 0)
        if mcap is not None and rrd is not None and rrd.resolve() == mcap.resolve():
            raise ParameterError(f"parameter rerun_path: {rrd} is also the recording (record_path); give another file")
        self._run_count = run + 1
        try:
            if mcap is not None:
                self.recorder = self._open_recorder(sim, mcap, topics, attachments)
            if modes:
                self.rerun = self._open_rerun(sim, modes, rrd)
            self._view_files = len(self.recorder.paths) if view_splits else 0
        except BaseException:
            made = [*(self.recorder.paths if self.recorder else ()), *(p for p in (mcap, rrd) if p)]
            try:
                self.close_sinks(abandon=True)
            finally:
                for path in made:  # checked above: none of them existed before this call
                    Path(path).unlink(missing_ok=True)
            raise

    def restart(self, sim) -> None:
        """Sim time restarts at 0 (a reset): new files (_resetN) keep each run in time order, in
        the recording and in the view alike."""
        self.close_sinks()
        self.open_sinks(sim)

    def paths(self) -> list[Path]:
        """The files of the current run (recording first)."""
        rrd = self.rerun.path if self.rerun is not None else None
        return [*(self.recorder.paths if self.recorder else ()), *([rrd] if rrd else ())]

    @property
    def _splitting(self) -> bool:
        s = self.settings
        return float(s.record_split_size_mb) > 0 or float(s.record_split_duration_s) > 0

    def _view_splits(self, modes: set[str], mcap: Path | None, rrd: Path | None) -> bool:
        """A split recording's view splits with it, file for file, when it only goes to an .rrd:
        each .rrd is closed with its footer, which frees what rerun keeps per chunk until the file
        closes (docs/performance.md, "Memory over a long run"). Live views do not split."""
        return self._splitting and mcap is not None and rrd is not None and modes == {"save"}

    def _follow_split(self) -> None:
        """The recording went on in a new file since the last block: so does the view, in the
        .rrd paired with it (or rerun_path's next <stem>_<i>)."""
        paths = self.recorder.paths
        if not self._view_files or len(paths) <= self._view_files:
            return
        self._view_files = len(paths)
        i = len(paths) - 1
        nxt = _split_name(self._view_base, i) if self._view_base is not None else Path(paths[i]).with_suffix(".rrd")
        if nxt.exists() or nxt.is_symlink():  # made since the start, which checked every <stem>_<i>
            self._warn(f"rerun_path: {nxt} appeared during the run; the node never replaces a file: the view "
                       f"goes on in {self.rerun.path}")
            return
        self.rerun.split(nxt)

    def _run_paths(self, sim, run: int, save: bool) -> tuple[Path | None, Path | None]:
        """The recording (the Recorder adds _<i> when splitting) and the .rrd of run `run` (0, then
        one per reset); None where there is none."""
        s = self.settings
        if self._base_mcap is None and s.record_path:  # {utc} is the node's start, for every run
            utc = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
            self._base_mcap = Path(str(s.record_path).replace("{scenario}", sim.scenario.name).replace("{utc}", utc))
        mcap = _numbered(self._base_mcap, run) if self._base_mcap is not None else None
        first = mcap
        if mcap is not None and self._splitting:  # the Recorder's first file
            first = mcap.with_name(f"{mcap.stem}_0{mcap.suffix or '.mcap'}")
        rrd = None
        if save:
            if s.rerun_path:
                rrd = _numbered(Path(s.rerun_path), run)
            elif first is not None:  # pair it with the recording: same name, .rrd
                rrd = first.with_suffix(".rrd")
            elif self._base_rrd is not None:  # the first run's fresh default name
                rrd = _numbered(self._base_rrd, run)
        return mcap, rrd

    def _checked_record_options(self) -> list[str] | None:
        s = self.settings
        topics = [t.strip() for t in s.record_topics.split(",") if t.strip()] or None
        if not s.record_path:
            return topics
        unknown = sorted(set(topics or ()) - set(self.builder.topic_types()))
        if unknown:
            raise ParameterError(f"parameter record_topics: {', '.join(unknown)} not published by this node "
                                 f"(choose from the topics in msgs_config/topics.yaml, or '' for all)")
        if s.record_compression not in COMPRESSIONS:
            raise ParameterError(f"parameter record_compression: {s.record_compression!r} is not one of "
                                 f"{', '.join(COMPRESSIONS)}")
        return topics

    def _checked_rerun_modes(self) -> set[str]:
        s = self.settings
        if not s.rerun or s.rerun == "off":
            return set()
        from ..viz.rerun_sink import parse_bind, parse_modes  # ValueError on a bad mode (caught in main)
        modes = parse_modes(s.rerun)
        parse_bind(s.rerun_bind)
        if "connect" in modes and not self._viewer_listens():
            modes.discard("connect")
        return modes

    def _viewer_listens(self) -> bool:
        """rerun=connect streams to a viewer that must already listen: rerun drops the whole view
        (after a wait at exit) when none does. Said at start, once, and the node runs on without it."""
        from ..viz.rerun_sink import DEFAULT_URL
        url = self.settings.rerun_url or DEFAULT_URL
        if self._connect_checked is not None:
            return self._connect_checked
        host, port = _url_address(url)
        try:
            socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
            self._connect_checked = True
        except OSError as exc:
            self._warn(f"rerun_url {url}: no viewer listens at {host}:{port} ({exc.strerror or exc}); "
                       f"the view is not streamed (start `rerun` first, or use rerun:=spawn)")
            self._connect_checked = False
        return self._connect_checked

    def _open_recorder(self, sim, path: Path, topics, attachments=()) -> Recorder:
        s = self.settings
        split_mb, split_s = float(s.record_split_size_mb), float(s.record_split_duration_s)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            return Recorder(path, self.builder.topic_types(), self.builder.qos(), scenario_yaml(sim),
                            topics=topics, compression=s.record_compression, chunk_size=RECORD_CHUNK_BYTES,
                            split_size_bytes=int(split_mb * 1e6) if split_mb > 0 else None,
                            split_duration_s=split_s if split_s > 0 else None,
                            flush_interval_s=float(s.record_flush_interval_s), attachments=attachments)
        except OSError as exc:
            raise ParameterError(f"parameter record_path: cannot write {path}: {exc.strerror}") from None

    def _open_rerun(self, sim, modes: set[str], path: Path | None):
        from ..viz.rerun_sink import RerunSink, parse_bind
        s = self.settings
        bind, port = parse_bind(s.rerun_bind)
        try:
            batch = {"min_batch_frames": SAVE_BATCH_FRAMES} if modes == {"save"} else {}
            sink = RerunSink.for_mode(",".join(sorted(modes)), sim, path=path, url=s.rerun_url or None, bind=bind,
                                      port=port, scale=float(s.rerun_scale),
                                      calm_frame_every=int(s.rerun_calm_every), **batch)
        except OSError as exc:
            raise ParameterError(f"parameter rerun_path: cannot write {path or exc.filename}: "
                                 f"{exc.strerror or exc}") from None
        if sink is not None and self._base_rrd is None and sink.path is not None:
            self._base_rrd = sink.path
        return sink

    def publish_block(self, block) -> None:
        """Publish every message of a block, record the same bytes, and draw the block."""
        self.publish_wire(wire_messages(self.builder, block))
        if self.rerun is not None:
            with self._writing(self.rerun):
                if self.recorder is not None:
                    self._follow_split()
                self.rerun.write(block)

    def publish_wire(self, entries) -> None:
        """Publish (topic, exact wire bytes, stamp ns) entries in order and record the same bytes."""
        pubs, rec = self.pubs, self.recorder
        if rec is None:
            for topic, data, _ in entries:
                pubs[topic].publish(data)
            return
        with self._writing(rec):
            for topic, data, stamp in entries:
                pubs[topic].publish(data)
                rec.write_wire(topic, data, stamp)

    def publish_clock(self, sim_time_s: float) -> None:
        t_ns = stamp_ns(sim_time_s)
        for topic in self._clock_topics:
            self._send(topic, clock_message(t_ns), t_ns)

    def publish_diagnostics(self, status: NodeStatus) -> None:
        if self._diagnostics_topics:  # the topic map may leave /diagnostics out
            msg, t_ns = diagnostic_array(status), stamp_ns(status.sim_time_s)
            for topic in self._diagnostics_topics:
                self._send(topic, msg, t_ns)

    def _send(self, topic: str, msg, t_ns: int) -> None:
        """Publish one message and, when recording, record it: serialized once to the exact
        wire bytes, so the file holds what subscribers receive."""
        if self.recorder is None:
            self.pubs[topic].publish(msg)
            return
        data = self.recorder.serialize(topic, msg)
        self.pubs[topic].publish(data)
        with self._writing(self.recorder):
            self.recorder.write_wire(topic, data, t_ns)

    @contextmanager
    def _writing(self, sink):
        """A write that fails (a full disk) ends every output: the failing file is abandoned
        (closed as it is on disk, no summary that would claim what is not there: `railsim
        recover` completes an MCAP), the other one closed; OutputError names the file."""
        try:
            yield
        except OSError as exc:
            path = _sink_file(sink, exc)
            try:
                self._close(sink, abandon=True)
                self.close_sinks()
            except OSError:
                pass  # this error is the one to report; a second full file says nothing new
            raise OutputError(path, exc) from None

    def close_sinks(self, abandon: bool = False) -> None:
        """Close the recording and the view (abandon: without the MCAP summary). Both get their
        turn; the first failure (OutputError, naming its file) is raised after."""
        error = None
        for sink in (self.recorder, self.rerun):
            if sink is not None:
                try:
                    self._close(sink, abandon)
                except OSError as exc:
                    error = error or OutputError(_sink_file(sink, exc), exc)
        self.recorder = self.rerun = None
        if error is not None:
            raise error

    def _close(self, sink, abandon: bool) -> None:
        if sink is self.recorder:
            self.recorder = None
        elif sink is self.rerun:
            self.rerun = None
        if abandon:
            if hasattr(sink, "abandon"):
                sink.abandon()
            # else the view after its write failed: closing would wait on rerun's writer once
            # more; the .rrd holds what it wrote, and the process ends soon
            return
        try:
            sink.close()
        except OSError:
            if hasattr(sink, "abandon"):
                sink.abandon()
            raise


class OutputError(RailsimError, OSError):
    """The recording or the view could not be written (e.g. a full disk); names the file."""

    def __init__(self, path, exc: OSError):
        super().__init__(exc.errno, exc.strerror or str(exc), str(path))

    def __str__(self) -> str:
        return f"cannot write {self.filename}: {self.strerror}"


def _sink_file(sink, exc: OSError) -> str:
    paths = getattr(sink, "paths", None)
    return str(exc.filename or (paths[-1] if paths else getattr(sink, "path", "?")))


def _numbered(path: Path, run: int) -> Path:
    """run 0: path; run N: <stem>_resetN<suffix>."""
    return path if run == 0 else path.with_name(f"{path.stem}_reset{run}{path.suffix}")


def _split_name(path: Path, i: int) -> Path:
    """The i-th file of a split output: <stem>_<i><suffix>, as the Recorder names its files."""
    return path.with_name(f"{path.stem}_{i}{path.suffix}")


def _taken(path: Path) -> bool:
    return path.exists() or any(path.parent.glob(f"{glob.escape(path.stem)}_[0-9]*{glob.escape(path.suffix)}"))


def check_new_file(param: str, path: Path, splits: bool = False) -> None:
    """The node never replaces a file: `path` (and, when splitting, any <stem>_<i> file) must not
    exist, and its directory (or the nearest existing ancestor, created later) must be writable."""
    if path.is_dir():
        raise ParameterError(f"parameter {param}: {path} is a directory; give a file name")
    if path.exists() or path.is_symlink():
        raise ParameterError(f"parameter {param}: {path} exists; the node never replaces a file: "
                             f"move it away or choose another {param}")
    if splits and _taken(path):
        raise ParameterError(f"parameter {param}: split files {path.stem}_<i>{path.suffix} exist beside {path}; "
                             f"move them away or choose another {param}")
    existing = path.parent
    while not existing.exists() and existing.parent != existing:
        existing = existing.parent
    if not existing.is_dir():
        raise ParameterError(f"parameter {param}: cannot write {path}: {existing} is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):  # also answers EROFS for root
        raise ParameterError(f"parameter {param}: cannot write {path}: directory {existing} is not writable")


def _url_address(url: str) -> tuple[str, int]:
    """rerun+http://127.0.0.1:9876/proxy -> ("127.0.0.1", 9876)."""
    parsed = urlsplit(url.removeprefix("rerun+"))
    try:
        port = parsed.port
    except ValueError:
        port = None
    if not parsed.hostname:
        raise ParameterError(f"parameter rerun_url: {url!r} is not a URL like rerun+http://127.0.0.1:9876/proxy")
    return parsed.hostname, port or (443 if parsed.scheme == "https" else 80)
