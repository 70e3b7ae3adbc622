"""The rerun 3D scene of a run: every rerun call that writes a recording lives in this module.

rerun-sdk's Python API changes between minor releases (it is pinned to 0.41.*), so its calls are
kept in three modules of this package: this one (logging, blueprint, sinks), `rrd.py` (reading an
.rrd back, pictures of it) and `viewer.py` (the viewer process we start). The scene is built from
plain numpy arrays (`Frames`, `Series`), so it can be fed from the simulation's `SampleBlock`s
(`rerun_sink.py`) or from an MCAP recording (`commands/view.py`).

Coordinates: rerun world is right-handed, z up, metres; x along the track (the wheel rolls towards
+x), y across. The core's vertical displacements are down-positive; here z = -scale * u. Every
vertical deviation (rail deflection, sleeper and soil displacements, the wheel's out-of-roundness,
the vehicle's dynamic displacements) is exaggerated by the same `SceneSettings.scale`, so what
touches on screen touches in the model.

Entities (all under `world/` for the 3D view, `plots/` for the time series):
  world/rail                      LineStrips3D, one strip per frame (the deformed rail)
  world/sleepers                  Boxes3D, centers per frame (sizes static)
  world/soil/layer_{1,2,3}        Boxes3D, centers per frame
  world/wheel_{w}                 Transform3D per frame (translation + rotation about +y)
  world/wheel_{w}/outline         LineStrips3D, static, drawn from R(phi) in the wheel's frame
  world/wheel_{w}/spokes          LineStrips3D, static (the spoke to the flat is red)
  world/contact_{w}               Points3D per frame
  world/force_{w}                 Arrows3D per frame, length = force * force_scale_m_per_n
  world/bogie_{i}, world/car_body_{i}   Boxes3D per frame, one per bogie / car body of the vehicle
  world/suspension_{w}            LineStrips3D per frame (axle-bogie, bogie-body springs)
  plots/contact_force/wheel_{w} (kN), plots/penetration/wheel_{w} (mm),
  plots/rail_deflection/wheel_{w} (mm, down +), plots/sleeper_acceleration/sleeper_{n} (m/s^2),
  plots/soil_acceleration/sleeper_{n}_layer_{k} (m/s^2)
Timeline: "sim_time" (duration, seconds).
"""

from __future__ import annotations

import errno
import math
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .data import Frames, Series
from .rrd_file import FLUSH_TIMEOUT_S, DiskRoom, flush_to_file, is_stuck
from .viewer import Viewer, check_bindable, spawn_viewer

APP_ID = "railsim"
TIMELINE = "sim_time"

# Drawing dimensions (metres); only the look of the scene, not the model.
RAIL_RADIUS_M = 0.03
SLEEPER_TOP_Z_M = -0.19  # below the rail head: R65 height 0.18 m + pad
SLEEPER_HALF_M = (0.14, 0.45, 0.11)
SOIL_TOP_Z_M = -0.45
SOIL_LAYER_PITCH_M = 0.26
SOIL_HALF_M = (0.22, 0.55, 0.10)
BOGIE_ABOVE_AXLE_M = 0.45
BOGIE_HALF_M = (1.10, 0.35, 0.12)
BODY_ABOVE_AXLE_M = 1.55
BODY_HALF_M = (1.80, 0.60, 0.45)

COLORS = {
    "rail": (90, 110, 140),
    "sleeper": (150, 150, 145),
    "soil": [(140, 100, 60), (120, 85, 50), (100, 70, 40)],
    "wheel": (170, 40, 40),
    "spoke": (110, 110, 110),
    "flat": (255, 40, 40),
    "contact": (255, 200, 0),
    "force": (255, 130, 0),
    "bogie": (70, 140, 90),
    "body": (60, 90, 170),
    "suspension": (200, 200, 200),
    "soil_plot": [(230, 140, 50), (80, 180, 220), (170, 110, 230)],  # distinct lines in the plots
}


@dataclass(frozen=True)
class SceneSettings:
    """How the scene is drawn and how often it is logged."""

    scale: float = 50.0  # exaggeration of every vertical deviation (displacements, out-of-roundness)
    force_scale_m_per_n: float = 2.0e-6  # force arrow length: 1 m per 500 kN
    wheel_points: int = 1440  # points of the wheel outline
    frame_every: int = 1  # log every n-th track snapshot (block.fields, 2 kHz by default)
    # Away from impacts log only every n-th of those (1 = all). A frame is near an impact when it
    # lies within impact_margin_s of a frame whose contact force differs from the static wheel
    # load by more than impact_force_ratio of it (any wheel; contact loss counts too).
    calm_frame_every: int = 1
    impact_force_ratio: float = 0.1
    impact_margin_s: float = 0.005
    plots: bool = True  # the time series beside the 3D view

    def __post_init__(self):
        if not (self.scale > 0 and math.isfinite(self.scale)):
            raise ValueError(f"scale: {self.scale} must be a positive number")
        if not self.force_scale_m_per_n > 0:
            raise ValueError(f"force_scale_m_per_n: {self.force_scale_m_per_n} must be positive")
        if self.wheel_points < 16:
            raise ValueError(f"wheel_points: {self.wheel_points} must be at least 16")
        if self.frame_every < 1:
            raise ValueError(f"frame_every: {self.frame_every} must be at least 1")
        if self.calm_frame_every < 1:
            raise ValueError(f"calm_frame_every: {self.calm_frame_every} must be at least 1")
        if not self.impact_force_ratio > 0:
            raise ValueError(f"impact_force_ratio: {self.impact_force_ratio} must be positive")
        if not self.impact_margin_s >= 0:
            raise ValueError(f"impact_margin_s: {self.impact_margin_s} must be >= 0")


def _scenario_key(sc) -> str:
    import hashlib

    from ..sim import scenario_to_yaml

    return hashlib.sha256(scenario_to_yaml(sc).encode()).hexdigest()[:12]


@dataclass(frozen=True)
class Part:
    """A bogie or car body, drawn as one box over the wheels it carries."""

    kind: str  # "bogie" | "car_body"
    wheels: tuple[int, ...]
    column: int  # column of vehicle_displacement_m[:, w, :] (its vertical DOF)


def _vehicle_layout(vehicle) -> tuple[tuple[Part, ...], tuple[int, ...]]:
    """(bogies and car bodies, the rim column of each wheel) from the core's VehicleModel: chain
    (wheels, 4) = DOF of car body, bogie, wheelset, contact mass (-1 absent); wheels sharing a DOF
    share the body."""
    chain = np.asarray(vehicle.chain)
    parts = []
    for kind, col in (("bogie", 1), ("car_body", 0)):
        for dof in dict.fromkeys(int(d) for d in chain[:, col] if d >= 0):
            parts.append(Part(kind, tuple(int(w) for w in np.flatnonzero(chain[:, col] == dof)), col))
    rim = tuple(3 if chain[w, 3] >= 0 else 2 for w in range(chain.shape[0]))
    return tuple(parts), rim


def _first_contact_x(sc) -> float:
    return float(sc.vehicle.start_position_m + sc.vehicle.speed_m_s * sc.wheel.first_flat_contact_time_s)


@dataclass(frozen=True)
class SceneGeometry:
    """What does not change during a run."""

    node_spacing_m: float
    sleeper_spacing_m: float
    wheel_radius_m: tuple[float, ...]  # nominal radius per wheel
    # R(phi) per wheel: the table the contact kernel interpolates (what touches in the model; cheap)
    wheel_radius_at: tuple[Callable[[np.ndarray], np.ndarray], ...]
    flat_angles_rad: tuple[tuple[float, ...], ...]  # body angle of each flat's centre, per wheel
    observed_sleepers: tuple[int, ...]
    focus_x_m: float = 0.0  # where the 3D view looks first: the first flat contact
    parts: tuple[Part, ...] = ()  # bogies and car bodies
    rim_columns: tuple[int, ...] = ()  # per wheel: column of the mass carrying the rim (contact mass or wheelset)
    wheel_offset_m: tuple[float, ...] = ()  # per wheel: x relative to the leading wheel
    static_wheel_load_n: tuple[float, ...] = ()  # per wheel: what "no impact" means for calm_frame_every
    name: str = "railsim"
    scenario_key: str = ""  # short hash of the scenario: the recording id of files

    @property
    def n_wheels(self) -> int:
        return len(self.wheel_radius_m)

    @classmethod
    def from_simulation(cls, sim) -> "SceneGeometry":
        sc = sim.scenario
        parts, rim = _vehicle_layout(sim.vehicle)
        return cls(
            node_spacing_m=float(sim.system.element_m),
            sleeper_spacing_m=float(sim.system.bay_m),
            wheel_radius_m=tuple(float(w.radius_m) for w in sim.wheels),
            wheel_radius_at=tuple(p.table_radius_at for p in sim.profiles),
            flat_angles_rad=tuple(tuple(math.radians(f.angle_deg) for f in w.flats) for w in sim.wheels),
            observed_sleepers=tuple(int(n) for n in sim.observed_sleepers),
            focus_x_m=_first_contact_x(sc),
            parts=parts, rim_columns=rim,
            wheel_offset_m=tuple(float(d) for d in sim.wheel_offset_m),
            static_wheel_load_n=tuple(float(f) for f in sim.static_wheel_load_n),
            name=sc.name,
            scenario_key=_scenario_key(sc),
        )

    @classmethod
    def from_scenario(cls, sc, observed_sleepers: Sequence[int] | None = None) -> "SceneGeometry":
        """Without building a Simulation (e.g. from the scenario stored in a recording)."""
        from ..sim.simulation import wheel_params
        from ..sim.vehicle import build_vehicle
        from ..sim.wheel import WheelProfile

        wheels = wheel_params(sc)
        vehicle = build_vehicle(sc)
        parts, rim = _vehicle_layout(vehicle)
        spacing = sc.track.sleeper_spacing_m
        if observed_sleepers is None:
            if sc.output.observed_sleepers:
                observed_sleepers = list(sc.output.observed_sleepers)
            else:
                observed_sleepers = [int(round(_first_contact_x(sc) / spacing))]
        return cls(
            node_spacing_m=spacing / sc.track.elements_per_bay,
            sleeper_spacing_m=spacing,
            wheel_radius_m=tuple(float(w.radius_m) for w in wheels),
            wheel_radius_at=tuple(WheelProfile.from_params(w).table_radius_at for w in wheels),
            flat_angles_rad=tuple(tuple(math.radians(f.angle_deg) for f in w.flats) for w in wheels),
            observed_sleepers=tuple(int(n) for n in observed_sleepers),
            focus_x_m=_first_contact_x(sc),
            parts=parts, rim_columns=rim,
            wheel_offset_m=tuple(float(d) for d in vehicle.wheel_offset_m),
            static_wheel_load_n=tuple(float(f) for f in vehicle.static_wheel_loads_n()),
            name=sc.name,
            scenario_key=_scenario_key(sc),
        )


def wheel_shape(radius_m: float, radius_at: Callable[[np.ndarray], np.ndarray], flat_angles_rad: Sequence[float],
                scale: float, points: int) -> tuple[rr.LineStrips3D, rr.LineStrips3D]:
    """A wheel in its own frame (x ahead, z up, body angle phi from the bottom): the outline
    R(phi) with its out-of-roundness exaggerated by `scale`, and the spokes (to the flats in red)."""
    phi = np.linspace(0.0, 2.0 * np.pi, points + 1)
    r = radius_m + scale * (np.asarray(radius_at(phi)) - radius_m)
    outline = np.stack([r * np.sin(phi), np.zeros_like(phi), -r * np.cos(phi)], axis=1)
    spokes, colors = [], []
    flats = list(flat_angles_rad)
    base = flats[0] if flats else 0.0
    others = [base + q * np.pi / 2 for q in range(0 if not flats else 1, 4)]
    for a in flats + others:
        rad = radius_m + scale * (float(radius_at(np.array([a]))[0]) - radius_m)
        spokes.append([[0.0, 0.0, 0.0], [rad * math.sin(a), 0.0, -rad * math.cos(a)]])
        colors.append(COLORS["flat"] if len(colors) < len(flats) else COLORS["spoke"])
    return (rr.LineStrips3D([outline], radii=0.012, colors=COLORS["wheel"]),
            rr.LineStrips3D(spokes, radii=0.008, colors=colors))


def blueprint(geometry: SceneGeometry, settings: SceneSettings) -> rrb.Blueprint:
    """3D view on the left, the plots stacked on the right, sim_time selected."""
    x = geometry.focus_x_m
    eye = rrb.archetypes.EyeControls3D(position=[x - 0.7, -3.6, 1.0], look_target=[x, 0.0, 0.3],
                                       eye_up=[0.0, 0.0, 1.0])
    view3d = rrb.Spatial3DView(origin="world", name="track", eye_controls=eye)
    plots = [rrb.TimeSeriesView(origin="plots/contact_force", name="contact force (kN)"),
             rrb.TimeSeriesView(origin="plots/penetration", name="penetration (mm)"),
             rrb.TimeSeriesView(origin="plots/rail_deflection", name="rail deflection (mm, down +)"),
             rrb.TimeSeriesView(origin="plots/sleeper_acceleration", name="sleeper acceleration (m/s²)"),
             rrb.TimeSeriesView(origin="plots/soil_acceleration", name="soil acceleration (m/s²)")]
    if not settings.plots:
        body = view3d
    else:
        body = rrb.Horizontal(view3d, rrb.Vertical(*plots), column_shares=[3, 2])
    return rrb.Blueprint(body, rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
                         rrb.SelectionPanel(state="hidden"), rrb.BlueprintPanel(state="hidden"),
                         auto_layout=False, auto_views=False)


def new_recording(recording_id: str) -> rr.RecordingStream:
    """A recording stream with no wall-clock data in it (deterministic files)."""
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


@dataclass(frozen=True)
class Streams:
    """A scene's recording stream and the blueprint stream its default blueprint goes through.
    Both go on from file to file (Scene.continued_in): rerun-sdk 0.41 keeps about 0.1 MB, and
    more for each entity logged, of every stream a process made until it ends, and its
    `set_sinks(default_blueprint=)` makes a new blueprint stream at each call: a stream or two
    per file grew a split view by about 3 MB a file (benchmarks/sink_memory.py view --split-s)."""

    data: rr.RecordingStream
    blueprint: rr.RecordingStream

    @classmethod
    def new(cls, recording_id: str) -> "Streams":
        # as rerun's create_in_memory_blueprint makes its blueprint stream, but kept
        bp = rr.RecordingStream._from_native(rr.bindings.new_blueprint(
            application_id=APP_ID, make_default=False, make_thread_default=False, default_enabled=True))
        bp.set_time("blueprint", sequence=0)
        return cls(new_recording(recording_id), bp)

    def set_sinks(self, sinks: list, default_blueprint: rrb.Blueprint) -> None:
        """`data.set_sinks(*sinks, default_blueprint=...)`, the blueprint logged to a fresh memory
        sink of the kept blueprint stream, which set_sinks drains into the new sinks."""
        storage = self.blueprint.memory_recording().storage
        default_blueprint._log_to_stream(self.blueprint)
        rr.bindings.set_sinks(sinks, default_blueprint=storage, recording=self.data.to_native())


@dataclass(frozen=True)
class Outputs:
    """Where a scene goes: any combination rerun allows."""

    save_path: Path | None = None  # write an .rrd
    connect_url: str | None = None  # stream to a running viewer/server (gRPC)
    spawn: bool = False  # start a native viewer and stream to it
    spawn_port: int = 9876
    spawn_bind: str = "127.0.0.1"  # where the spawned viewer's gRPC server listens
    serve_bind: str | None = None  # host a gRPC server (e.g. "127.0.0.1")
    serve_port: int = 9876

    @property
    def live(self) -> bool:
        """A viewer or server gets the scene (not only a file)."""
        return bool(self.spawn or self.connect_url or self.serve_bind)


class Scene:
    """Logs the scene of one run to a rerun recording stream."""

    def __init__(self, geometry: SceneGeometry, outputs: Outputs,
                 settings: SceneSettings | None = None, recording_id: str | None = None,
                 streams: Streams | None = None):
        """`streams`: the streams to go on with (continued_in) instead of new ones."""
        self.geometry = geometry
        self.settings = settings or SceneSettings()
        self.outputs = outputs
        if streams is None:
            # Files: the same scenario gives the same id (deterministic); live streams: a fresh id
            # per run, so a viewer shows runs side by side instead of merging them.
            if recording_id is None:
                recording_id = str(uuid.uuid4()) if outputs.live else f"{geometry.name}-{geometry.scenario_key}"
            streams = Streams.new(recording_id)
        self.streams = streams
        self.rec = self.streams.data
        self.frames_logged = 0
        self.samples_logged = 0
        self._field_counter = 0  # snapshots seen, for frame_every
        self._last_impact_s = -math.inf  # latest frame near an impact, carried across batches
        self._vehicle_ref: np.ndarray | None = None
        self._server_uri: str | None = None
        self._viewer: Viewer | None = None  # a spawned viewer stays open after close()
        self._attach(outputs)
        # An .rrd alone (simulate --rrd, view): its disk is watched, see DiskRoom.
        self._room = DiskRoom(outputs.save_path) if outputs.save_path is not None and not outputs.live else None
        self._log_static()

    # --- outputs ------------------------------------------------------------------------------

    def _attach(self, out: Outputs) -> None:
        # What can fail comes first, so a failure leaves nothing behind (no empty .rrd, no server).
        sinks = []
        if out.serve_bind:
            check_bindable(out.serve_bind, out.serve_port)  # rerun would only log it and fail later
        if out.spawn:
            self._viewer = spawn_viewer(out.spawn_port, out.spawn_bind)
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{out.spawn_port}/proxy"))
        if out.save_path is not None:
            Path(out.save_path).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(out.save_path)))
        if out.connect_url:
            sinks.append(rr.GrpcSink(out.connect_url))
        if out.serve_bind:
            server = rr.GrpcServerSink(bind_ip=out.serve_bind, port=out.serve_port)
            self._server_uri = server.uri
            sinks.append(server)
        if not sinks:
            raise ValueError("Scene needs at least one output (save, spawn, connect or serve)")
        try:
            self.streams.set_sinks(sinks, blueprint(self.geometry, self.settings))
        except RuntimeError as exc:  # rerun-sdk 0.41: "Failed to create file: ..." and the like
            if out.save_path is None:
                raise
            raise OSError(errno.EIO, str(exc).partition(", path:")[0], str(out.save_path)) from None

    @property
    def server_uri(self) -> str | None:
        """The URL a viewer connects to when the scene hosts a gRPC server."""
        return self._server_uri

    # --- fixed geometry -----------------------------------------------------------------------

    def _log_static(self) -> None:
        rec, g, s = self.rec, self.geometry, self.settings
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/rail", rr.LineStrips3D.from_fields(radii=RAIL_RADIUS_M, colors=COLORS["rail"]), static=True)
        rec.log("world/sleepers", rr.Boxes3D(half_sizes=[SLEEPER_HALF_M], colors=COLORS["sleeper"],
                                             fill_mode="solid"), static=True)
        for k in range(3):
            rec.log(f"world/soil/layer_{k + 1}", rr.Boxes3D(half_sizes=[SOIL_HALF_M], colors=COLORS["soil"][k],
                                                            fill_mode="solid"), static=True)
        for w in range(g.n_wheels):
            self._log_wheel_shape(w)
            rec.log(f"world/contact_{w}", rr.Points3D.from_fields(radii=0.03, colors=COLORS["contact"]),
                    static=True)
            rec.log(f"world/force_{w}", rr.Arrows3D.from_fields(radii=0.02, colors=COLORS["force"]),
                    static=True)
            rec.log(f"world/suspension_{w}", rr.LineStrips3D.from_fields(radii=0.01, colors=COLORS["suspension"]),
                    static=True)
        for path, part in self._part_paths():
            bogie = part.kind == "bogie"
            rec.log(path, rr.Boxes3D(half_sizes=[self._part_half(part)], colors=COLORS["bogie" if bogie else "body"],
                                     fill_mode="solid" if bogie else None), static=True)
        if s.plots:
            self._log_series_styles()

    def _log_wheel_shape(self, w: int) -> None:
        """Wheel w in its own frame: the outline R(phi) and the spokes (to the flats in red)."""
        g, s = self.geometry, self.settings
        outline, spokes = wheel_shape(g.wheel_radius_m[w], g.wheel_radius_at[w], g.flat_angles_rad[w], s.scale,
                                      s.wheel_points)
        self.rec.log(f"world/wheel_{w}/outline", outline, static=True)
        self.rec.log(f"world/wheel_{w}/spokes", spokes, static=True)

    def _part_paths(self) -> list[tuple[str, Part]]:
        count: dict[str, int] = {}
        out = []
        for part in self.geometry.parts:
            i = count[part.kind] = count.get(part.kind, -1) + 1
            out.append((f"world/{part.kind}_{i}", part))
        return out

    def _part_half(self, part: Part) -> tuple[float, float, float]:
        half = BOGIE_HALF_M if part.kind == "bogie" else BODY_HALF_M
        off = [self.geometry.wheel_offset_m[w] for w in part.wheels] if self.geometry.wheel_offset_m else [0.0]
        span = max(off) - min(off)
        extra = 0.5 if part.kind == "bogie" else 1.2  # beyond the outermost wheels
        return (half[0] if span == 0 else span / 2 + extra, half[1], half[2])

    def _log_series_styles(self) -> None:
        rec, g = self.rec, self.geometry
        for w in range(g.n_wheels):
            rec.log(f"plots/contact_force/wheel_{w}", rr.SeriesLines(names=f"wheel {w}", colors=COLORS["force"]),
                    static=True)
            rec.log(f"plots/penetration/wheel_{w}", rr.SeriesLines(names=f"wheel {w}", colors=COLORS["wheel"]),
                    static=True)
            rec.log(f"plots/rail_deflection/wheel_{w}", rr.SeriesLines(names=f"under wheel {w}",
                                                                       colors=COLORS["rail"]), static=True)
        for n in g.observed_sleepers:
            rec.log(f"plots/sleeper_acceleration/sleeper_{n}",
                    rr.SeriesLines(names=f"sleeper {n}", colors=COLORS["sleeper"]), static=True)
            for k in range(3):
                rec.log(f"plots/soil_acceleration/sleeper_{n}_layer_{k + 1}",
                        rr.SeriesLines(names=f"sleeper {n} layer {k + 1}", colors=COLORS["soil_plot"][k]), static=True)

    # --- per frame ----------------------------------------------------------------------------

    def _frames_to_keep(self, fr: Frames) -> np.ndarray:
        """frame_every everywhere, calm_frame_every on top of it away from impacts. The margin
        before an impact reaches back only within this batch (the sink batches 10 ms by default;
        the force already departs from the static load while the flat comes round)."""
        s, f = self.settings, len(fr)
        index = self._field_counter + np.arange(f)
        keep = index % s.frame_every == 0
        static = np.asarray(self.geometry.static_wheel_load_n)
        if s.calm_frame_every == 1 or static.size == 0:
            return keep
        deviates = (np.abs(fr.contact_normal_force_n - static) > s.impact_force_ratio * static).any(axis=1)
        impacts = np.concatenate([[self._last_impact_s], fr.time_s[deviates]])
        # Distance of every frame to the nearest impact frame (before or after it).
        pos = np.searchsorted(impacts, fr.time_s)
        before = impacts[np.clip(pos - 1, 0, impacts.size - 1)]
        after = impacts[np.clip(pos, 0, impacts.size - 1)]
        near = np.minimum(np.abs(fr.time_s - before), np.abs(after - fr.time_s)) <= s.impact_margin_s + 1e-12
        if deviates.any():
            self._last_impact_s = float(fr.time_s[deviates][-1])
        return keep & (near | (index % (s.frame_every * s.calm_frame_every) == 0))

    def _decimate(self, fr: Frames) -> Frames:
        """The frames of this batch that are logged (frame_every, calm_frame_every)."""
        if len(fr) == 0:
            return fr
        keep = self._frames_to_keep(fr)
        self._field_counter += len(fr)
        return fr if keep.all() else fr.take(np.flatnonzero(keep))

    def log_frames(self, fr: Frames) -> int:
        """Log whole-track snapshots as one batch per entity. Returns the number of frames logged."""
        fr = self._decimate(fr)
        f = len(fr)
        if f == 0:
            return 0
        if self._vehicle_ref is None:
            self._vehicle_ref = fr.vehicle_displacement_m[0].copy()
        if self._room is not None:
            self._room.check("frames", f)
        index = [rr.TimeColumn(TIMELINE, duration=fr.time_s)]
        self._log_rail(fr, index)
        self._log_sleepers_and_soil(fr, index)
        axle_z = np.empty((f, self.geometry.n_wheels))
        for w in range(self.geometry.n_wheels):
            axle_z[:, w] = self._log_wheel(fr, index, w)
            self._log_contact(fr, index, w)
        bodies = self._log_vehicle_bodies(fr, index)
        self._log_suspension(fr, index, axle_z, bodies)
        self.frames_logged += f
        self._flush_to_watched_disk("frames", f)
        return f

    def _log_rail(self, fr: Frames, index: list) -> None:
        """The deformed rail: node i at origin + i h."""
        k = self.settings.scale
        n_nodes = fr.rail_deflection_m.shape[1]
        x = fr.window_origin_m[:, None] + np.arange(n_nodes)[None, :] * self.geometry.node_spacing_m
        rail = np.stack([x, np.zeros_like(x), -k * fr.rail_deflection_m], axis=2)
        self.rec.send_columns("world/rail", indexes=index, columns=rr.LineStrips3D.columns(strips=rail))

    def _log_sleepers_and_soil(self, fr: Frames, index: list) -> None:
        """Sleepers and the three soil masses under each: sleeper j at origin + j L."""
        k = self.settings.scale
        n_sl = fr.sleeper_displacement_m.shape[1]
        xs = fr.window_origin_m[:, None] + np.arange(n_sl)[None, :] * self.geometry.sleeper_spacing_m
        lengths = np.full(len(fr), n_sl)

        def send(path: str, zc: np.ndarray) -> None:
            centers = np.stack([xs, np.zeros_like(xs), zc], axis=2).reshape(-1, 3)
            self.rec.send_columns(path, indexes=index, columns=rr.Boxes3D.columns(centers=centers).partition(lengths))

        send("world/sleepers", SLEEPER_TOP_Z_M - SLEEPER_HALF_M[2] - k * fr.sleeper_displacement_m)
        for layer in range(3):
            send(f"world/soil/layer_{layer + 1}", SOIL_TOP_Z_M - SOIL_HALF_M[2] - layer * SOIL_LAYER_PITCH_M
                 - k * fr.soil_displacement_m[:, :, layer])

    def _log_wheel(self, fr: Frames, index: list, w: int) -> np.ndarray:
        """Wheel w's transform (its outline and spokes are static in its frame); returns the axle's z."""
        g, f = self.geometry, len(fr)
        rim = g.rim_columns[w] if g.rim_columns else 3
        axle_z = g.wheel_radius_m[w] - self.settings.scale * fr.vehicle_displacement_m[:, w, rim]
        half = 0.5 * fr.wheel_angle_rad[:, w]
        quat = np.stack([np.zeros(f), np.sin(half), np.zeros(f), np.cos(half)], axis=1)
        centre = np.stack([fr.wheel_position_m[:, w], np.zeros(f), axle_z], axis=1)
        self.rec.send_columns(f"world/wheel_{w}", indexes=index,
                              columns=rr.Transform3D.columns(translation=centre, quaternion=quat))
        return axle_z

    def _log_contact(self, fr: Frames, index: list, w: int) -> None:
        """Wheel w's contact point on the deformed rail under the wheel centre, and its force arrow."""
        g, f = self.geometry, len(fr)
        xw = fr.wheel_position_m[:, w]
        n_nodes = fr.rail_deflection_m.shape[1]
        pos = (xw - fr.window_origin_m) / g.node_spacing_m
        i0 = np.clip(np.floor(pos).astype(int), 0, n_nodes - 2)
        t = np.clip(pos - i0, 0.0, 1.0)
        rows = np.arange(f)
        w_rail = (1 - t) * fr.rail_deflection_m[rows, i0] + t * fr.rail_deflection_m[rows, i0 + 1]
        contact = np.stack([xw, np.zeros(f), -self.settings.scale * w_rail], axis=1)
        self.rec.send_columns(f"world/contact_{w}", indexes=index, columns=rr.Points3D.columns(positions=contact))
        force = fr.contact_normal_force_n[:, w] * self.settings.force_scale_m_per_n
        vectors = np.stack([np.zeros(f), np.zeros(f), force], axis=1)
        self.rec.send_columns(f"world/force_{w}", indexes=index,
                              columns=rr.Arrows3D.columns(origins=contact, vectors=vectors))

    def _log_vehicle_bodies(self, fr: Frames, index: list) -> dict[tuple[str, int], tuple[np.ndarray, np.ndarray]]:
        """Bogies and car bodies: their dynamic displacement from the first frame (static
        equilibrium) at a fixed height above the axles; x = the middle of their wheels. Returns
        (kind, wheel) -> (x, z) of the body over that wheel, for the springs."""
        g, ref, k = self.geometry, self._vehicle_ref, self.settings.scale
        above = {"bogie": BOGIE_ABOVE_AXLE_M, "car_body": BODY_ABOVE_AXLE_M}
        bodies: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]] = {}
        for path, part in self._part_paths():
            w0, c = part.wheels[0], part.column
            z = g.wheel_radius_m[w0] + above[part.kind] - k * (fr.vehicle_displacement_m[:, w0, c] - ref[w0, c])
            x = fr.wheel_position_m[:, list(part.wheels)].mean(axis=1)
            for w in part.wheels:
                bodies[(part.kind, w)] = (x, z)
            self.rec.send_columns(path, indexes=index,
                                  columns=rr.Boxes3D.columns(centers=np.stack([x, np.zeros(len(fr)), z], axis=1)))
        return bodies

    def _log_suspension(self, fr: Frames, index: list, axle_z: np.ndarray,
                        bodies: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]]) -> None:
        """Springs per wheel: axle to bogie bottom (at the wheel); bogie top to body bottom (at the
        bogie's middle, drawn with the bogie's first wheel only)."""
        g, f = self.geometry, len(fr)
        y = np.zeros(f)
        first_of_bogie = {p.wheels[0] for p in g.parts if p.kind == "bogie"}
        for w in range(g.n_wheels):
            if ("bogie", w) not in bodies:
                continue
            xw, (xb, zb) = fr.wheel_position_m[:, w], bodies[("bogie", w)]
            strips = [np.stack([np.stack([xw, y, axle_z[:, w]], 1), np.stack([xw, y, zb - BOGIE_HALF_M[2]], 1)], 1)]
            if ("car_body", w) in bodies and w in first_of_bogie:
                zc = bodies[("car_body", w)][1]
                strips.append(np.stack([np.stack([xb, y, zb + BOGIE_HALF_M[2]], 1),
                                        np.stack([xb, y, zc - BODY_HALF_M[2]], 1)], 1))
            springs = np.stack(strips, axis=1)  # (f, strips, 2 points, 3)
            self.rec.send_columns(f"world/suspension_{w}", indexes=index,
                                  columns=rr.LineStrips3D.columns(strips=springs.reshape(-1, 2, 3)).partition(
                                      np.full(f, len(strips))))

    def log_series(self, se: Series) -> None:
        if not self.settings.plots or len(se) == 0:
            return
        rec, g = self.rec, self.geometry
        if self._room is not None:
            self._room.check("samples", len(se))
        index = [rr.TimeColumn(TIMELINE, duration=se.time_s)]

        def send(path: str, values: np.ndarray) -> None:
            rec.send_columns(path, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, float)))

        for w in range(g.n_wheels):
            send(f"plots/contact_force/wheel_{w}", se.contact_normal_force_n[:, w] / 1e3)
            send(f"plots/penetration/wheel_{w}", se.penetration_m[:, w] * 1e3)
            send(f"plots/rail_deflection/wheel_{w}", se.rail_deflection_m[:, w] * 1e3)
        for j, n in enumerate(g.observed_sleepers):
            send(f"plots/sleeper_acceleration/sleeper_{n}", se.sleeper_acceleration_m_s2[:, j])
            for layer in range(3):
                send(f"plots/soil_acceleration/sleeper_{n}_layer_{layer + 1}", se.soil_acceleration_m_s2[:, j, layer])
        self.samples_logged += len(se)
        self._flush_to_watched_disk("samples", len(se))

    def _flush_to_watched_disk(self, kind: str, items: int) -> None:
        """After each batch (snapshots or plots) on a watched disk: nothing is left pending in
        rerun's writer, so when the room runs out the file's close writes only its footer, and a
        file rerun failed to write stops the run here."""
        if self._room is not None:
            flush_to_file(self.rec, self.outputs.save_path)
            self._room.grown(kind, items)

    def continued_in(self, save_path: Path) -> "Scene":
        """This scene's file completed, and a new scene saved to `save_path` that goes on where
        it stopped: on the same streams (see Streams), the file sink replaced, which closes the
        old file with its footer; the same recording id, so a viewer opening the files together
        shows one run; the decimation's phase and the vehicle's reference carried over."""
        if self.outputs.live:
            raise ValueError("only a scene saved to a file alone can go on in another file")
        flush_to_file(self.rec, self.outputs.save_path)  # a writer that failed raises here, naming the file
        nxt = Scene(self.geometry, Outputs(save_path=Path(save_path)), self.settings, streams=self.streams)
        nxt.frames_logged, nxt.samples_logged = self.frames_logged, self.samples_logged
        nxt._field_counter, nxt._last_impact_s = self._field_counter, self._last_impact_s
        nxt._vehicle_ref = self._vehicle_ref
        return nxt

    def close(self) -> None:
        if is_stuck(self.rec):  # its writer failed: a flush or disconnect would wait forever
            return
        try:
            if self.outputs.save_path is not None:
                flush_to_file(self.rec, self.outputs.save_path)
            else:
                self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        finally:
            self.rec.disconnect()
