"""The rerun view of a recording with wayside instruments (a train's passage), from `PassageData`.
Its rerun calls live here beside `scene.py`'s (the same pinned rerun-sdk 0.41 API).

A passage file holds no track snapshots and no per-wheel motion, and a freight train is 200-280
wheels over tens of seconds, so the view is built from what the file does hold, at a cost that
follows the wheels near the site:
  world/site/rail, world/site/sleepers       the site's stretch of track (static): the instruments'
                                             extent plus `approach_m` on each side
  world/site/cribs, world/site/instruments   the instrumented cribs (between their gauges) and the
                                             accelerometers and load cells, labelled (static)
  world/wheels/wheel_{i}                     Transform3D (translation) on the frame grid only while
                                             the wheel is on the stretch, then cleared; x = the
                                             core's kinematics, start + offset + speed t
  world/wheels/wheel_{i}/disc                its rotation (speed / radius), the outline R(phi) with
                                             the flats (exaggerated by `scale`) and spokes
  world/wheels/wheel_{i}/label               wheel, wagon, the detector's peak and alarm, the truth
  plots/{kind}/{instrument}                  each instrument's signal: its min/max envelope per
                                             `signal_bin_s` (both extremes at their own times)
  plots/detector/*                           per wheel the detector's peak load at its peak time
                                             (flat wheels red), the alarm levels
  log/detector                               one line per wheel at its peak time
Timeline "sim_time". Bytes: a wheel costs its shape and label once plus one row per frame on the
stretch (independent of the train's length); a signal two scalars per bin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .passage_data import PassageData
from .passage_report import KIND_PANELS, AxleRow, axle_rows
from .rrd_file import DiskRoom, flush_to_file, is_stuck
from .scene import COLORS, SLEEPER_HALF_M, SLEEPER_TOP_Z_M, TIMELINE, new_recording, wheel_shape

INSTRUMENT_COLORS = {"shear_bridge": (40, 200, 120), "rail_accelerometer": (240, 200, 40),
                     "sleeper_accelerometer": (240, 120, 40), "load_cell": (200, 80, 220)}
ALARM_RGB = [(230, 150, 0), (200, 20, 20), (120, 0, 0)]
WHEELS_PER_FLUSH = 16


@dataclass(frozen=True)
class PassageSceneSettings:
    """How the passage is drawn and how finely it is logged."""

    scale: float = 50.0  # exaggeration of the wheels' out-of-roundness (the flats)
    frame_rate_hz: float = 500.0  # wheel transforms: one row per 2 ms while the wheel is on the stretch
    signal_bin_s: float = 5e-4  # signals: min and max per 0.5 ms (a 2 ms impact spans four bins)
    approach_m: float = 3.0  # stretch drawn beyond the first and the last instrument
    wheel_points: int = 360  # outline points (1 degree)
    plots: bool = True

    def __post_init__(self):
        for name in ("scale", "frame_rate_hz", "signal_bin_s"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name}: {v} must be a positive number")
        if not (self.approach_m >= 0 and math.isfinite(self.approach_m)):
            raise ValueError(f"approach_m: {self.approach_m} must be >= 0")
        if self.wheel_points < 16:
            raise ValueError(f"wheel_points: {self.wheel_points} must be at least 16")


def stretch_m(data: PassageData, settings: PassageSceneSettings) -> tuple[float, float]:
    lo, hi = data.site_extent_m()
    return lo - settings.approach_m, hi + settings.approach_m


def wheel_frames_s(data: PassageData, wheel: int, settings: PassageSceneSettings) -> np.ndarray:
    """The frame-grid times (k / frame_rate_hz) at which the wheel is on the stretch, within the file's span."""
    lo, hi = stretch_m(data, settings)
    start = data.scenario.vehicle.start_position_m + data.truth[wheel].offset_m
    t_in, t_out = (lo - start) / data.speed_m_s, (hi - start) / data.speed_m_s
    t_in, t_out = max(t_in, data.span_s[0]), min(t_out, data.span_s[1])
    if t_out < t_in:
        return np.zeros(0)
    k0, k1 = math.ceil(t_in * settings.frame_rate_hz - 1e-9), math.floor(t_out * settings.frame_rate_hz + 1e-9)
    return np.arange(k0, k1 + 1) / settings.frame_rate_hz


def _label(row: AxleRow) -> str:
    text = f"wheel {row.wheel} (wagon {row.wagon})"
    text += f": {row.peak_load_n / 1e3:.0f} kN" if row.measured else ": not measured"
    if row.alarm_index:
        text += f" ALARM {row.alarm_level_n / 1e3:.0f} kN"
    if row.has_flat:
        text += f"; flat {row.flat_label}"
    return text


def passage_blueprint(data: PassageData, settings: PassageSceneSettings) -> rrb.Blueprint:
    lo, hi = data.site_extent_m()
    mid = 0.5 * (lo + hi)
    eye = rrb.archetypes.EyeControls3D(position=[mid - 1.0, -6.5, 1.8], look_target=[mid, 0.0, 0.3],
                                       eye_up=[0.0, 0.0, 1.0])
    view3d = rrb.Spatial3DView(origin="world", name="track", eye_controls=eye)
    if not settings.plots:
        body = view3d
    else:
        kinds = {i.kind for i in data.instruments}
        plots = [rrb.TimeSeriesView(origin=f"plots/{kind}", name=f"{name} ({unit})")
                 for kind, name, _, unit in KIND_PANELS if kind in kinds]
        plots.append(rrb.TimeSeriesView(origin="plots/detector", name="detector peak load per wheel (kN)"))
        right = rrb.Vertical(*plots, rrb.TextLogView(origin="log", name="detector"))
        body = rrb.Horizontal(view3d, right, column_shares=[3, 2])
    return rrb.Blueprint(body, rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
                         rrb.SelectionPanel(state="hidden"), rrb.BlueprintPanel(state="hidden"),
                         auto_layout=False, auto_views=False)


class PassageScene:
    """Writes the view of one passage to an .rrd."""

    def __init__(self, data: PassageData, save_path: str | Path, settings: PassageSceneSettings | None = None):
        self.data = data
        self.settings = settings or PassageSceneSettings()
        self.save_path = Path(save_path)
        self.rows = axle_rows(data)
        self.wheel_rows = 0  # wheel transform rows logged
        self.signal_samples = 0  # scalars logged for the signals
        self.rec = new_recording(f"{data.scenario.name}-passage")
        self.save_path.parent.mkdir(parents=True, exist_ok=True)
        self._room = DiskRoom(self.save_path)  # as Scene: never let rerun's writer meet a full disk
        self.rec.set_sinks(rr.FileSink(str(self.save_path)), default_blueprint=passage_blueprint(data, self.settings))

    def write(self, *, wheels: bool = True, signals: bool = True) -> None:
        """Log the site, then the wheels and the signals (either may be left out: size studies)."""
        self._log_site()
        if wheels:
            self._log_wheels()
        if signals and self.settings.plots:
            self._log_signals()
            self._log_detector()

    # --- the site -----------------------------------------------------------------------------

    def _log_site(self) -> None:
        rec, d = self.rec, self.data
        lo, hi = stretch_m(d, self.settings)
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/site/rail", rr.LineStrips3D([[[lo, 0.0, 0.0], [hi, 0.0, 0.0]]], radii=0.03,
                                                   colors=COLORS["rail"]), static=True)
        spacing = d.scenario.track.sleeper_spacing_m
        ks = np.arange(math.ceil(lo / spacing), math.floor(hi / spacing) + 1)
        centers = np.stack([ks * spacing, np.zeros(ks.size), np.full(ks.size, SLEEPER_TOP_Z_M - SLEEPER_HALF_M[2])], 1)
        rec.log("world/site/sleepers", rr.Boxes3D(centers=centers, half_sizes=[SLEEPER_HALF_M], colors=COLORS["sleeper"],
                                                  fill_mode="solid"), static=True)
        bridges = [i for i in d.instruments if i.gauge_x_m]
        if bridges:
            rec.log("world/site/cribs", rr.Boxes3D(
                centers=[[i.x_m, 0.0, -0.02] for i in bridges],
                half_sizes=[[0.5 * abs(i.gauge_x_m[1] - i.gauge_x_m[0]), 0.05, 0.02] for i in bridges],
                colors=INSTRUMENT_COLORS["shear_bridge"], labels=[i.name for i in bridges]), static=True)
        others = [i for i in d.instruments if not i.gauge_x_m]
        if others:
            z = {"rail_accelerometer": -0.12, "sleeper_accelerometer": SLEEPER_TOP_Z_M + 0.02, "load_cell": -0.17}
            rec.log("world/site/instruments", rr.Points3D(
                [[i.x_m, -0.25, z[i.kind]] for i in others], radii=0.04,
                colors=[INSTRUMENT_COLORS[i.kind] for i in others], labels=[i.name for i in others]), static=True)

    # --- the wheels ---------------------------------------------------------------------------

    def _log_wheels(self) -> None:
        from ..sim.simulation import wheel_params
        from ..sim.wheel import WheelProfile, initial_rotation_rad

        d, s = self.data, self.settings
        speed = d.speed_m_s
        for wp, row in zip(wheel_params(d.scenario), self.rows):
            t = wheel_frames_s(d, row.wheel, s)
            if t.size == 0:
                continue
            if row.wheel % WHEELS_PER_FLUSH == 0:
                self._flush_batch()
            path = f"world/wheels/wheel_{row.wheel}"
            x = d.wheel_x_m(row.wheel, t)
            theta = initial_rotation_rad(wp, speed) + speed / wp.radius_m * t
            index = [rr.TimeColumn(TIMELINE, duration=t)]
            self.rec.set_time(TIMELINE, duration=float(t[0]))
            outline, spokes = wheel_shape(wp.radius_m, WheelProfile.from_params(wp).table_radius_at,
                                          [math.radians(f.angle_deg) for f in wp.flats], s.scale, s.wheel_points)
            self.rec.log(f"{path}/disc/outline", outline)
            self.rec.log(f"{path}/disc/spokes", spokes)
            color = ALARM_RGB[min(row.alarm_index - 1, 2)] if row.alarm_index else (
                COLORS["flat"] if row.has_flat else (220, 220, 220))
            self.rec.log(f"{path}/label", rr.Points3D([[0.0, 0.0, wp.radius_m + 0.25]], radii=0.02, colors=color,
                                                      labels=_label(row)))
            centre = np.stack([x, np.zeros(t.size), np.full(t.size, wp.radius_m)], 1)
            self.rec.send_columns(path, indexes=index, columns=rr.Transform3D.columns(translation=centre))
            half = 0.5 * theta
            quat = np.stack([np.zeros(t.size), np.sin(half), np.zeros(t.size), np.cos(half)], 1)
            self.rec.send_columns(f"{path}/disc", indexes=index, columns=rr.Transform3D.columns(quaternion=quat))
            # Off the stretch after its last frame: nothing of the wheel is drawn from then on.
            self.rec.set_time(TIMELINE, duration=float(t[-1]) + 0.5 / s.frame_rate_hz)
            self.rec.log(path, rr.Clear(recursive=True))
            self.wheel_rows += int(t.size)

    # --- the plots ----------------------------------------------------------------------------

    def _log_signals(self) -> None:
        scale = {kind: k for kind, _, k, _ in KIND_PANELS}
        for inst in self.data.instruments:
            self._flush_batch()
            path = f"plots/{inst.kind}/{inst.name}"
            self.rec.log(path, rr.SeriesLines(names=inst.name, colors=INSTRUMENT_COLORS[inst.kind]), static=True)
            t, v = self.data.signals[inst.name].points()
            if t.size:
                self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                                      columns=rr.Scalars.columns(scalars=v * scale[inst.kind]))
            self.signal_samples += int(t.size)

    def _log_detector(self) -> None:
        d = self.data
        t0, t1 = d.span_s
        for k, level in enumerate(d.alarm_levels_n):
            path = f"plots/detector/alarm_level_{k + 1}"
            self.rec.log(path, rr.SeriesLines(names=f"alarm level {k + 1}", colors=ALARM_RGB[min(k, 2)]), static=True)
            self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=[t0, t1])],
                                  columns=rr.Scalars.columns(scalars=[level / 1e3] * 2))
        for flat, name, color in ((False, "round_wheels", (110, 160, 230)), (True, "flat_wheels", COLORS["flat"])):
            rows = [r for r in self.rows if r.measured and r.has_flat == flat]
            path = f"plots/detector/{name}"
            self.rec.log(path, rr.SeriesPoints(names=name.replace("_", " "), colors=color, marker_sizes=4.0),
                         static=True)
            if rows:
                t = np.array([d.detector[r.wheel].peak_time_s for r in rows])
                order = np.argsort(t, kind="stable")
                self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t[order])],
                                      columns=rr.Scalars.columns(scalars=np.array([r.peak_load_n / 1e3 for r in rows])[order]))
        for r in self.rows:
            det = d.detector.get(r.wheel)
            if det is None or math.isnan(det.peak_time_s):
                continue
            self.rec.set_time(TIMELINE, duration=det.peak_time_s)
            self.rec.log("log/detector", rr.TextLog(_label(r), level="WARN" if r.alarm_index else "INFO"))

    def _flush_batch(self) -> None:
        """What is logged so far onto the disk, and room there for the next batch."""
        flush_to_file(self.rec, self.save_path)
        self._room.grown()
        self._room.check()

    def close(self) -> None:
        if is_stuck(self.rec):  # its writer failed: a flush or disconnect would wait forever
            return
        try:
            flush_to_file(self.rec, self.save_path)
        finally:
            self.rec.disconnect()


def rrd_from_passage(data: PassageData, rrd_path: str | Path, settings: PassageSceneSettings | None = None, *,
                     wheels: bool = True, signals: bool = True) -> PassageScene:
    """Write the view of `data` to rrd_path; the scene (with its counts) is returned closed."""
    scene = PassageScene(data, rrd_path, settings)
    try:
        scene.write(wheels=wheels, signals=signals)
    finally:
        scene.close()
    return scene
