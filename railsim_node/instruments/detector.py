"""Detector-style summary per passing wheel from the crib shear bridges (a wheel impact load
detector): peak load, mean load, dynamic ratio (peak over the wheel's static load), alarms.

A wheel is measured by a bridge while it is between the bridge's gauges, at least
`edge_margin_m` from each (near a gauge the bridge sees only part of the load). Its position is
the core's: x = start_position + wheel offset + speed t, taken at the sample time less the
bridge filter's delay, so the window follows the filtered signal. A wheel's summary is final
once it has passed the last gauge of the site; `events()` hands each final summary out once
(the ROS layer publishes them), `wheel_summaries()` gives every wheel so far.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..sim import Simulation
from .config import DetectorSpec


@dataclass(frozen=True)
class WheelSummary:
    wheel: int
    static_load_n: float
    peak_load_n: float  # NaN (None in as_dict): no bridge has measured this wheel yet
    peak_time_s: float
    peak_bridge: str
    mean_load_n: float  # mean over every measured sample of every bridge
    dynamic_ratio: float  # peak_load_n / static_load_n
    alarm_level_n: float  # highest alarm level reached (0: none)
    alarm_index: int  # 0: none, 1: the lowest level, ...
    bridges_measured: int
    complete: bool  # the wheel has passed the whole site

    def as_dict(self) -> dict:
        """Plain data; NaN (not measured) as None, so JSON summaries stay standard JSON."""
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(self).items()}


class _Pass:
    """What one bridge has seen of one wheel."""

    __slots__ = ("peak", "peak_t", "total", "count")

    def __init__(self):
        self.peak, self.peak_t, self.total, self.count = -np.inf, np.nan, 0.0, 0


class WheelDetector:
    def __init__(self, sim: Simulation, bridges: list[tuple[str, float, float, float]], spec: DetectorSpec):
        """bridges: (name, x_left_m, x_right_m, filter delay s) of every shear bridge."""
        self.spec = spec
        self.bridges = bridges
        self._x0 = sim.scenario.vehicle.start_position_m + np.asarray(sim.wheel_offset_m, dtype=float)
        self._speed = float(sim.scenario.vehicle.speed_m_s)
        self._static = np.asarray(sim.static_wheel_load_n, dtype=float)
        self._site_end_m = max((b[2] for b in bridges), default=-np.inf) - spec.edge_margin_m
        self.reset()

    def reset(self) -> None:
        self._passes = {(w, b[0]): _Pass() for w in range(self._x0.size) for b in self.bridges}
        self._reported = np.zeros(self._x0.size, dtype=bool)
        self._last_t = 0.0

    def feed(self, readings: dict) -> None:
        m = self.spec.edge_margin_m
        for name, x_left, x_right, delay in self.bridges:
            r = readings[name]
            if r.time_s.size == 0:
                continue
            self._last_t = max(self._last_t, float(r.time_s[-1]))
            load = r.channel("load")
            # only the wheels that are in the gated zone at some time of this block (long trains)
            x_first = self._x0 + self._speed * (r.time_s[0] - delay)
            x_last = self._x0 + self._speed * (r.time_s[-1] - delay)
            near = np.flatnonzero((x_last >= x_left + m) & (x_first <= x_right - m))
            x = self._x0[None, near] + self._speed * (r.time_s[:, None] - delay)  # (n, near wheels)
            inside = (x >= x_left + m) & (x <= x_right - m)
            for j in np.flatnonzero(inside.any(axis=0)):
                w, sel = near[j], inside[:, j]
                vals = load[sel]
                p = self._passes[(int(w), name)]
                i = int(np.argmax(vals))
                if vals[i] > p.peak:
                    p.peak, p.peak_t = float(vals[i]), float(r.time_s[sel][i])
                p.total += float(vals.sum())
                p.count += int(vals.size)

    def _summary(self, w: int, complete: bool) -> WheelSummary:
        passes = [(name, self._passes[(w, name)]) for name, *_ in self.bridges]
        seen = [(name, p) for name, p in passes if p.count]
        static = float(self._static[w])
        if not seen:
            return WheelSummary(w, static, np.nan, np.nan, "", np.nan, np.nan, 0.0, 0, 0, complete)
        name, best = max(seen, key=lambda item: item[1].peak)
        mean = sum(p.total for _, p in seen) / sum(p.count for _, p in seen)
        levels = self.spec.alarm_levels_n
        reached = [lv for lv in levels if best.peak >= lv]
        return WheelSummary(w, static, best.peak, best.peak_t, name, mean, best.peak / static,
                            max(reached, default=0.0), len(reached), len(seen), complete)

    def _passed_site(self) -> np.ndarray:
        return self._x0 + self._speed * self._last_t > self._site_end_m

    def events(self) -> list[WheelSummary]:
        """Final summaries of the wheels that have left the site since the last call."""
        new = np.flatnonzero(self._passed_site() & ~self._reported)
        self._reported[new] = True
        return [self._summary(int(w), True) for w in new]

    def wheel_summaries(self) -> list[WheelSummary]:
        passed = self._passed_site()
        return [self._summary(w, bool(passed[w])) for w in range(self._x0.size)]
