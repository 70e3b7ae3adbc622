"""Figures of docs/validation.md ("Wayside instruments and trains"): the instrument signals of
the paper's case and of a four-axle wagon with one flat wheel (run by hand, ~1-2 min).

    .venv/bin/python benchmarks/instruments_figures.py [--out docs/figures]

Writes instruments_paper.png, instruments_wagon_flat.png and instruments_summary.json (the
detector figures per wheel of both runs, and the run settings).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from railsim_node.instruments import instrumented_simulation, load_instruments  # noqa: E402
from railsim_node.sim import load_scenario  # noqa: E402

PAPER = ["solver.dt_s=1e-6"]  # the paper's step, 0.12 s, 100 km/h, 100 mm flat
FLAT = "[{length_m: 0.1, angle_deg: 0.0, shape: sharp, depth_m: 0.0}]"
WAGON_FLAT_WHEEL = 2  # third axle (leading axle of the rear bogie)


def wagon_overrides(speed_m_s: float = 100 / 3.6, sleeper_m: float = 0.5435) -> list[str]:
    """Four-axle wagon at dt 1e-5 s, round wheels but one, whose flat hits mid-crib 4."""
    offset = -8.65  # wheel 2 behind the leading wheel (bogie pivots 8.65 m apart, axles +-0.925 m)
    t_hit = (4.5 * sleeper_m - offset) / speed_m_s
    return ["solver.dt_s=1e-5", "train.layout=wagon", "wheel.flats=[]", "solver.duration_s=0.52",
            f"train.wheels=[{{index: {WAGON_FLAT_WHEEL}, flats: {FLAT}, first_flat_contact_time_s: {t_hit:.6f}}}]"]


def run(overrides: list[str]):
    sc = load_scenario(None, overrides)
    sim, iset = instrumented_simulation(sc, load_instruments(None))
    total = int(round(sc.solver.duration_s / sim.dt_s))
    parts, core_t, core_f = {}, [], []
    while sim.steps < total:
        block = sim.step(min(20000, total - sim.steps))
        core_t.append(block.time_s)
        core_f.append(block.contact_normal_force_n)
        for name, r in iset.process(block).items():
            parts.setdefault(name, []).append((r.time_s, r.values))
    sig = {n: (np.concatenate([t for t, _ in p]), np.concatenate([v for _, v in p])) for n, p in parts.items()}
    return sim, iset, sig, np.concatenate(core_t), np.concatenate(core_f)


def _panels(fig_title: str, sim, iset, sig, core_t, core_f, path: Path, zoom: tuple[float, float] | None):
    bridges = [s.name for s in iset.config.instruments if s.kind == "shear_bridge"]
    cols = 2 if zoom else 1
    fig, axes = plt.subplots(5, cols, figsize=(7 * cols, 12), sharex="col", squeeze=False)
    levels = iset.config.detector.alarm_levels_n
    for c in range(cols):
        ax = axes[:, c]
        for w in range(core_f.shape[1]):
            ax[0].plot(core_t, core_f[:, w] / 1e3, color="0.6", lw=0.8, ls="--",
                       label="contact force (core)" if w == 0 else None)
        for name in bridges:
            t, v = sig[name]
            ax[0].plot(t, v[:, 0] / 1e3, lw=1.0, label=name)
        for lv in levels:
            ax[0].axhline(lv / 1e3, color="r", lw=0.6, ls=":")
        ax[0].set_ylabel("crib bridge load, kN")
        t, v = sig["crib_4"]
        ax[1].plot(t, v[:, 1] * 1e6, label="crib_4 left gauge")
        ax[1].plot(t, v[:, 2] * 1e6, label="crib_4 right gauge")
        ax[1].set_ylabel("shear strain, µm/m")
        for name in ("pad_4", "pad_5"):
            t, v = sig[name]
            ax[2].plot(t, v[:, 0] / 1e3, label=name)
        ax[2].set_ylabel("pad load cell, kN")
        t, v = sig["rail_foot_4"]
        ax[3].plot(t, v[:, 0], lw=0.8, color="C4", label="rail foot, mid-crib 4")
        ax[3].set_ylabel("rail accel. (up), m/s²")
        t, v = sig["sleeper_4_acc"]
        ax[4].plot(t, v[:, 0], lw=0.8, color="C5", label="sleeper 4")
        ax[4].set_ylabel("sleeper accel. (up), m/s²")
        ax[4].set_xlabel("time, s")
        for a in ax:
            a.grid(alpha=0.3)
            a.legend(fontsize=7, loc="upper left")
        if c == 1:
            for a in ax:
                a.set_xlim(*zoom)
            ax[0].set_title("close-up of the impact", fontsize=9)
    fig.suptitle(fig_title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {}
    sim, iset, sig, t, f = run(PAPER)
    (w,) = iset.summary()["wheels"]
    _panels(f"Paper case (100 km/h, 100 mm flat, dt 1e-6 s) under the default site: detector peak "
            f"{w['peak_load_n'] / 1e3:.0f} kN in {w['peak_bridge']} (contact force peak {f.max() / 1e3:.0f} kN)",
            sim, iset, sig, t, f, args.out / "instruments_paper.png", zoom=(0.082, 0.092))
    summary["paper"] = {"overrides": PAPER, "detector": iset.summary(), "core_wheels": sim.summary()["wheels"]}
    ov = wagon_overrides()
    sim, iset, sig, t, f = run(ov)
    if abs(sim.wheel_offset_m[WAGON_FLAT_WHEEL] + 8.65) > 1e-9:
        raise SystemExit(f"wheel {WAGON_FLAT_WHEEL} is at {sim.wheel_offset_m[WAGON_FLAT_WHEEL]} m, not -8.65 m: "
                         "update wagon_overrides()")
    wheels = iset.summary()["wheels"]
    hit = wheels[WAGON_FLAT_WHEEL]
    _panels(f"Four-axle wagon, 100 km/h, round wheels but wheel {WAGON_FLAT_WHEEL} (100 mm flat), dt 1e-5 s: "
            f"detector peaks " + ", ".join(f"{x['peak_load_n'] / 1e3:.0f}" for x in wheels) + " kN",
            sim, iset, sig, t, f, args.out / "instruments_wagon_flat.png",
            zoom=(hit["peak_time_s"] - 0.01, hit["peak_time_s"] + 0.012))
    summary["wagon_flat"] = {"overrides": ov, "detector": iset.summary(), "core_wheels": sim.summary()["wheels"],
                             "contact_force_n_at_detector_peaks": [
                                 [float(np.interp(wh["peak_time_s"], t, f[:, k])) for k in range(f.shape[1])]
                                 for wh in wheels]}
    (args.out / "instruments_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    for key, s in summary.items():
        for wh in s["detector"]["wheels"]:
            print(f"{key:10} wheel {wh['wheel']}: peak {wh['peak_load_n'] / 1e3:7.1f} kN at {wh['peak_time_s']:.4f} s "
                  f"({wh['peak_bridge']}), ratio {wh['dynamic_ratio']:.2f}, alarm {wh['alarm_level_n'] / 1e3:.0f} kN")


if __name__ == "__main__":
    main()
