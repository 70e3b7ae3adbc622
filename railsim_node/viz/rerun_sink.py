"""`RerunSink`: the simulation's sample blocks into the rerun 3D scene (`scene.py`).

    sink = RerunSink("run.rrd", sim)                    # what `railsim simulate --rrd` does
    sink = RerunSink.for_mode("spawn,save", sim)        # the node's `rerun` parameter
    for block in ...: sink.write(block)
    sink.close()

Modes (`for_mode`; combine with "," or "+", e.g. "spawn,save"):
  off      nothing (for_mode returns None)
  save     write an .rrd (default path recordings/<scenario>-<UTC time>.rrd); the headless default
  spawn    start a native rerun viewer (its gRPC server on `bind`:`port`, default 127.0.0.1:9876;
           if something already listens there, stream to it) and stream to it; the viewer stays
           open after the run
  connect  stream to a running viewer or server at `url` (gRPC, default rerun+http://127.0.0.1:9876/proxy)
  serve    host a gRPC server on `bind` (default 127.0.0.1, never all interfaces unless asked) and
           `port`; viewers connect with `rerun <sink.server_uri>`
They combine (rerun tees one recording into several sinks), except spawn with serve: the spawned
viewer is already the gRPC server on `bind`:`port`.

Sim time must not go back within one sink: after `sim.reset()` close the sink and open a new one
(a fresh default path and, for live modes, a fresh recording that the viewer shows beside the old).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from .data import frames_from_block, series_from_block
from .scene import Outputs, Scene, SceneGeometry, SceneSettings

MODES = ("off", "save", "spawn", "connect", "serve")
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"


def _fresh_path(directory: Path, name: str) -> Path:
    """recordings/<scenario>-<UTC time>.rrd, never an existing file (a node reset within the same second)."""
    stem = f"{name}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"
    path, n = directory / f"{stem}.rrd", 1
    while path.exists():
        path, n = directory / f"{stem}-{n}.rrd", n + 1
    return path


def parse_bind(text: str) -> tuple[str, int]:
    """"127.0.0.1:9876" -> ("127.0.0.1", 9876): where spawn's viewer and serve's server listen."""
    host, sep, port = str(text).strip().rpartition(":")
    host = host.strip("[]")  # [::1]:9876
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"rerun_bind: {text!r} is not HOST:PORT with a port in [1, 65535] "
                         f"(e.g. 127.0.0.1:9876; 0.0.0.0:9876 for every interface)")
    return host, int(port)


def parse_modes(mode: str | list[str] | tuple[str, ...]) -> set[str]:
    """"spawn,save" -> {"spawn", "save"}; raises ValueError naming the allowed values."""
    parts = mode if isinstance(mode, (list, tuple)) else str(mode).replace("+", ",").split(",")
    modes = {p.strip().lower() for p in parts if p.strip()}
    bad = modes - set(MODES)
    if bad or not modes:
        raise ValueError(f"rerun: {mode!r} is not a mode; allowed: {', '.join(MODES)} "
                         f"(several joined with ',', e.g. 'spawn,save')")
    if "off" in modes and len(modes) > 1:
        raise ValueError(f"rerun: {mode!r} combines 'off' with other modes")
    return modes - {"off"}


class RerunSink:
    """A `Sink` (railsim_node/sinks.py) that draws the run in rerun.

    `path` (an .rrd file) is the offline case; `outputs` (scene.Outputs) replaces it for live modes.
    `settings` (scene.SceneSettings) sets the exaggeration, force arrow scale and frame decimation.
    `min_batch_frames`: blocks are buffered until this many track snapshots are pending, so a node
    stepping in small chunks still logs in batches (1 = log every block as it comes). Default 20
    snapshots = 10 ms of sim time at 2 kHz (benchmarks/bench_rerun.py: with 1 ms blocks this cuts the
    sink's cost about 7x)."""

    def __init__(self, path: str | Path | None, sim, *, outputs: Outputs | None = None,
                 settings: SceneSettings | None = None, min_batch_frames: int = 20,
                 recording_id: str | None = None):
        if outputs is None:
            if path is None:
                raise ValueError("RerunSink needs a path or outputs")
            outputs = Outputs(save_path=Path(path))
        self.geometry = SceneGeometry.from_simulation(sim)
        self.scene = Scene(self.geometry, outputs, settings, recording_id=recording_id)
        self.min_batch_frames = max(1, int(min_batch_frames))
        self._pending: list = []
        self._pending_frames = 0
        self._pending_samples = 0
        # Vehicle displacements of the latest sample, carried over to interpolate across blocks.
        st = sim.track_state()
        self._last_t = np.array([st.time_s])
        self._last_u = np.asarray(st.vehicle_displacement_m)[None].astype(float)
        self.closed = False

    @classmethod
    def for_mode(cls, mode, sim, path: str | Path | None = None, url: str | None = None, *,
                 port: int = 9876, bind: str = "127.0.0.1", recordings_dir: str | Path = "recordings",
                 settings: SceneSettings | None = None, scale: float | None = None,
                 calm_frame_every: int | None = None, min_batch_frames: int = 20) -> "RerunSink | None":
        """The node's `rerun` parameter: see the module docstring. Returns None for "off". A bad
        mode, an address a server cannot listen on, or a viewer that will not start: ValueError."""
        modes = parse_modes(mode)
        if not modes:
            return None
        settings = settings or SceneSettings()
        # The node's rerun_scale and rerun_calm_every; errors name the node parameter.
        for param, field, value in (("rerun_scale", "scale", scale),
                                    ("rerun_calm_every", "calm_frame_every", calm_frame_every)):
            if value is not None:
                try:
                    settings = dataclasses.replace(settings, **{field: value})
                except ValueError as exc:
                    raise ValueError(f"{param}: {str(exc).partition(': ')[2]}") from None
        if {"spawn", "serve"} <= modes:
            raise ValueError(f"rerun: {mode!r}: the spawned viewer already serves gRPC on {bind}:{port} "
                             f"(other viewers connect there); use spawn or serve, not both")
        save = None
        if "save" in modes:
            save = Path(path) if path else _fresh_path(Path(recordings_dir), sim.scenario.name)
        outputs = Outputs(save_path=save,
                          connect_url=(url or DEFAULT_URL) if "connect" in modes else None,
                          spawn="spawn" in modes, spawn_port=port, spawn_bind=bind,
                          serve_bind=bind if "serve" in modes else None, serve_port=port)
        try:
            return cls(None, sim, outputs=outputs, settings=settings, min_batch_frames=min_batch_frames)
        except RuntimeError as exc:  # the viewer would not start (no display, no rerun binary)
            raise ValueError(f"rerun: {mode}: {exc}") from exc

    @property
    def path(self) -> Path | None:
        return self.scene.outputs.save_path

    @property
    def server_uri(self) -> str | None:
        return self.scene.server_uri

    def write(self, block) -> None:
        if self.closed:
            raise RuntimeError("RerunSink.write after close")
        if len(block) == 0 and len(block.fields) == 0:
            return
        self._pending.append(block)
        self._pending_frames += len(block.fields)
        self._pending_samples += len(block)
        # Enough snapshots, or (runs without snapshots) enough samples for the plots.
        if self._pending_frames >= self.min_batch_frames or self._pending_samples >= 5 * self.min_batch_frames:
            self._flush()

    def _flush(self) -> None:
        if not self._pending:
            return
        blocks, self._pending, self._pending_frames, self._pending_samples = self._pending, [], 0, 0
        block = blocks[0] if len(blocks) == 1 else type(blocks[0]).concatenate(blocks)
        t = np.concatenate([self._last_t, block.time_s])
        u = np.concatenate([self._last_u, block.vehicle_displacement_m])
        self.scene.log_frames(frames_from_block(block, t, u))
        self.scene.log_series(series_from_block(block))
        if len(block):
            self._last_t = block.time_s[-1:].copy()
            self._last_u = block.vehicle_displacement_m[-1:].copy()

    def split(self, path: str | Path) -> None:
        """Go on in a new .rrd (a saved view only): what is pending goes into the current file,
        which is closed whole; the new one starts with the fixed geometry, so it stands alone."""
        self._flush()
        self.scene = self.scene.continued_in(Path(path))

    @property
    def frames_logged(self) -> int:
        return self.scene.frames_logged

    def close(self) -> None:
        if self.closed:
            return
        try:
            self._flush()
        finally:
            self.closed = True
            self.scene.close()
