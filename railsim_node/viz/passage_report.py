"""PNG pictures of a recording with wayside instruments (a train's passage), from `PassageData`:

  train_report.png        what a wheel impact load detector prints for a train: every axle's peak
                          load in train order (bars; wagon boundaries dotted) against the alarm
                          levels (dashed), the static load (ticks), the wheels that have flats in
                          the truth in red with their flat lengths, the alarms marked above their bars
  instrument_signals.png  every instrument's signal over the whole recording, one panel per
                          instrument kind, drawn through its min/max envelope (`envelope.py`) so
                          every peak shows however long the passage; the times the flat wheels
                          are over the site's middle marked

`axle_rows` is the table the train report draws (tests check it); `make_passage_report` returns the
files, those rows and the data of every signal line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .passage_data import PassageData

PASSAGE_PNG_NAMES = ("train_report", "instrument_signals")
REPORT_BINS = 4000  # envelope bins over the whole recording: 2 points each, readable at ~2000 px

COLOR_ROUND, COLOR_FLAT, COLOR_UNMEASURED = "#4a78b0", "#d62020", "#9a9a9a"
ALARM_COLORS = ("#e69500", "#8b0000", "#4b0000")
KIND_PANELS = (("shear_bridge", "shear bridge load", 1e-3, "kN"),
               ("rail_accelerometer", "rail foot acceleration (up +)", 1.0, "m/s²"),
               ("sleeper_accelerometer", "sleeper acceleration (up +)", 1.0, "m/s²"),
               ("load_cell", "pad load cell force", 1e-3, "kN"))


@dataclass(frozen=True)
class AxleRow:
    """One wheel (one axle on the modelled rail) as the train report draws it."""

    wheel: int
    wagon: int
    peak_load_n: float  # the detector's; NaN: not measured
    static_load_n: float
    alarm_index: int  # 0: none, 1: the lowest level, ...
    alarm_level_n: float
    flat_lengths_m: tuple[float, ...]  # from the truth

    @property
    def measured(self) -> bool:
        return not math.isnan(self.peak_load_n)

    @property
    def has_flat(self) -> bool:
        return bool(self.flat_lengths_m)

    @property
    def color(self) -> str:
        if not self.measured:
            return COLOR_UNMEASURED
        return COLOR_FLAT if self.has_flat else COLOR_ROUND

    @property
    def flat_label(self) -> str:
        return "+".join(f"{1e3 * f:.0f}" for f in self.flat_lengths_m) + " mm" if self.has_flat else ""


def axle_rows(data: PassageData) -> list[AxleRow]:
    """Every wheel of the truth in train order, with the detector's result where it has one."""
    rows = []
    for t in data.truth:
        d = data.detector.get(t.wheel)
        peak = d.peak_load_n if d is not None else math.nan
        rows.append(AxleRow(wheel=t.wheel, wagon=t.wagon, peak_load_n=peak,
                            static_load_n=d.static_load_n if d is not None and not math.isnan(d.static_load_n)
                            else t.static_load_n,
                            alarm_index=d.alarm_index if d is not None else 0,
                            alarm_level_n=d.alarm_level_n if d is not None else 0.0,
                            flat_lengths_m=t.flat_lengths_m))
    return rows


def wagon_boundaries(rows: list[AxleRow]) -> list[float]:
    """x of the dotted lines between wagons (between the bars of wheel i - 1 and i)."""
    return [r.wheel - 0.5 for prev, r in zip(rows, rows[1:]) if r.wagon != prev.wagon]


@dataclass
class PassageReport:
    paths: list[Path] = field(default_factory=list)
    rows: list[AxleRow] = field(default_factory=list)
    signal_lines: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # name -> (s, unit)


def _train_report(plt, data: PassageData, rows: list[AxleRow], title: str):
    n = len(rows)
    fig, ax = plt.subplots(figsize=(min(24.0, max(9.0, 4.0 + 0.08 * n)), 5.6), constrained_layout=True)
    x = np.array([r.wheel for r in rows])
    peak_kn = np.array([r.peak_load_n / 1e3 if r.measured else 0.0 for r in rows])
    ax.bar(x, peak_kn, width=0.8, color=[r.color for r in rows], edgecolor="none")
    ax.scatter(x, [r.static_load_n / 1e3 for r in rows], marker="_", s=60, color="black", lw=1.2,
               label="static load", zorder=3)
    for k, level in enumerate(data.alarm_levels_n):
        ax.axhline(level / 1e3, color=ALARM_COLORS[min(k, len(ALARM_COLORS) - 1)], ls="--", lw=1.0,
                   label=f"alarm level {k + 1}: {level / 1e3:.0f} kN")
    for b in wagon_boundaries(rows):
        ax.axvline(b, color="0.55", ls=":", lw=0.8)
    top = max([peak_kn.max(initial=0.0)] + [lv / 1e3 for lv in data.alarm_levels_n]) * 1.18 or 1.0
    small = n <= 80  # text per wheel stays readable up to about 80 bars
    for r, h in zip(rows, peak_kn):
        if r.has_flat:
            ax.text(r.wheel, h + 0.01 * top, r.flat_label, rotation=90, ha="center", va="bottom", fontsize=7,
                    color=COLOR_FLAT)
        if r.alarm_index:
            ax.scatter([r.wheel], [0.97 * top], marker="v", s=40,
                       color=ALARM_COLORS[min(r.alarm_index - 1, len(ALARM_COLORS) - 1)], zorder=4)
        if not r.measured:
            ax.scatter([r.wheel], [0.0], marker="x", s=20, color=COLOR_UNMEASURED, zorder=4)
    wagons = sorted({r.wagon for r in rows})
    step = max(1, math.ceil(len(wagons) / 30))
    for w in wagons[::step]:
        wheels = [r.wheel for r in rows if r.wagon == w]
        ax.text(np.mean(wheels), 0.93 * top, f"wagon {w}" if small else str(w), ha="center", fontsize=7, color="0.35")
    ax.set_ylim(0, top)
    ax.set_xlim(-0.7, n - 0.3)
    ax.set_xlabel("wheel (train order, 0 leads)")
    ax.set_ylabel("detector peak load (kN)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in (COLOR_ROUND, COLOR_FLAT)]
    labels = ["round wheel (truth)", "wheel with flats (truth; flat length)"]
    h, lab = ax.get_legend_handles_labels()
    alarms = sum(1 for r in rows if r.alarm_index)
    measured = sum(1 for r in rows if r.measured)
    ax.legend(handles + h, labels + lab, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13),
              ncol=3 + len(data.alarm_levels_n), frameon=False)
    ax.set_title(f"{title}\n{n} wheels, {measured} measured, {alarms} alarms (▼), "
                 f"{sum(1 for r in rows if r.has_flat)} with flats", fontsize=9)
    ax.grid(True, axis="y", lw=0.3)
    return fig


def _flat_passing_times(data: PassageData) -> list[tuple[float, str]]:
    """(time the wheel is over the middle of the site, label) of every flat wheel."""
    lo, hi = data.site_extent_m()
    middle = 0.5 * (lo + hi)
    out = []
    for t in data.truth:
        if t.flat_lengths_m:
            at = (middle - data.scenario.vehicle.start_position_m - t.offset_m) / data.speed_m_s
            out.append((at, f"wheel {t.wheel}"))
    return out


def _instrument_signals(plt, data: PassageData, title: str, lines: dict):
    panels = [p for p in KIND_PANELS if any(i.kind == p[0] for i in data.instruments)]
    fig, axes = plt.subplots(len(panels), 1, figsize=(12, 2.4 * len(panels) + 0.8), sharex=True, squeeze=False,
                             constrained_layout=True)
    flats = _flat_passing_times(data)
    t0, t1 = data.span_s
    for ax, (kind, name, k, unit) in zip(axes[:, 0], panels):
        for inst in (i for i in data.instruments if i.kind == kind):
            t, v = data.signals[inst.name].points()
            lines[inst.name] = (t, v * k)
            ax.plot(t, v * k, lw=0.6, label=inst.name)
        for at, label in flats:
            if t0 <= at <= t1:
                ax.axvline(at, color=COLOR_FLAT, lw=0.6, alpha=0.5)
        ax.set_ylabel(unit)
        ax.set_title(name, fontsize=9)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=4)
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 0].set_xlim(t0, t1)
    any_env = next(iter(data.signals.values()))
    fig.suptitle(f"{title}\nmin/max envelope per {1e3 * any_env.bin_s:.3g} ms; red lines: flat wheels over the "
                 f"site's middle ({', '.join(label for _, label in flats) or 'none'})", fontsize=9)
    return fig


def make_passage_report(data: PassageData, out_dir: str | Path, *, title: str = "", dpi: int = 110) -> PassageReport:
    """Write train_report.png and instrument_signals.png into out_dir."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    if not data.truth:
        raise ValueError("no wheels to report")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = PassageReport(rows=axle_rows(data))
    figures = {"train_report": _train_report(plt, data, report.rows, title),
               "instrument_signals": _instrument_signals(plt, data, title, report.signal_lines)}
    for name in PASSAGE_PNG_NAMES:
        path = out / f"{name}.png"
        figures[name].savefig(path, dpi=dpi)
        plt.close(figures[name])
        report.paths.append(path)
    return report
