"""Item 3 of docs/validation.md: speed sweep 20-160 km/h and flat-length sweep 20-100 mm.

    .venv/bin/python benchmarks/validation/sweeps.py

The paper case with one change: speed (100 mm flat) or flat length (100 km/h); sharp and rounded
(cosine recess of the same length, chord depth) flats; with the default contact mass (110.7 kg on
k_bg12) and with the wheelset (640 kg) directly in contact (contact_mass_kg = 0). dt = 1e-5, the
first flat contact at 0.01 s, duration long enough for the flat to pass plus 15 ms. Spot checks at
dt = 1e-6. Writes docs/figures/sweeps.json/.csv and sweep_speed.png, sweep_length.png. ~2 min.
"""

from __future__ import annotations

import numpy as np

from common import run, save_csv, save_fig, save_json

import matplotlib.pyplot as plt

SPEEDS = list(range(20, 161, 10))
LENGTHS_MM = list(range(20, 101, 10))
SHAPES = ("sharp", "rounded")
MASSES = (("110.7", "contact mass 110.7 kg (default)"), ("0", "wheelset 640 kg in contact"))
T0 = 0.01


def overrides(speed_kmh: float, length_m: float, shape: str, contact_mass: str, dt: float = 1e-5) -> list[str]:
    duration = T0 + length_m / (speed_kmh / 3.6) + 0.015
    return [f"vehicle.speed_kmh={speed_kmh}", f"vehicle.contact_mass_kg={contact_mass}",
            f"wheel.flats=[{{length_m: {length_m}, angle_deg: 0.0, shape: {shape}, depth_m: 0.0}}]",
            f"wheel.first_flat_contact_time_s={T0}", f"solver.duration_s={duration:.6f}", f"solver.dt_s={dt}"]


def one(sweep, speed, length, shape, mass, dt=1e-5) -> dict:
    s, _, _ = run(overrides(speed, length, shape, mass, dt), rate_hz=1e5,
                  label=f"{sweep}: {speed:.0f} km/h, {length * 1e3:.0f} mm {shape}, m_c={mass}, dt={dt:g}")
    return {"sweep": sweep, "speed_kmh": speed, "flat_length_mm": length * 1e3, "shape": shape,
            "contact_mass_kg": float(mass), "dt_s": dt,
            "peak_contact_force_n": s["peak_contact_force_n"],
            "dynamic_factor": s["peak_contact_force_n"] / s["static_wheel_load_n"],
            "longest_contact_loss_s": s["longest_contact_loss_s"],
            "peak_sleeper_acceleration_g": s["peak_sleeper_acceleration_g"],
            "impact_velocity_m_s": s.get("impact_velocity_m_s"),
            "peak_contact_force_time_s": s["peak_contact_force_time_s"],
            "flat_depth_m": s["flat_depth_m"], "static_wheel_load_n": s["static_wheel_load_n"]}


def main() -> None:
    rows = []
    n = (len(SPEEDS) + len(LENGTHS_MM)) * len(SHAPES) * len(MASSES)
    print(f"sweeps: {n} runs + spot checks at dt = 1e-6", flush=True)
    for mass, _ in MASSES:
        for shape in SHAPES:
            for v in SPEEDS:
                rows.append(one("speed", float(v), 0.1, shape, mass))
            for mm in LENGTHS_MM:
                rows.append(one("length", 100.0, mm / 1e3, shape, mass))
    checks = []
    for v in (40.0, 100.0, 160.0):
        fine = one("dt check", v, 0.1, "sharp", "110.7", dt=1e-6)
        coarse = next(r for r in rows if r["sweep"] == "speed" and r["speed_kmh"] == v and r["shape"] == "sharp"
                      and r["contact_mass_kg"] == 110.7)
        checks.append({"speed_kmh": v, "peak_force_dt1e-6_n": fine["peak_contact_force_n"],
                       "peak_force_dt1e-5_n": coarse["peak_contact_force_n"],
                       "relative_error": coarse["peak_contact_force_n"] / fine["peak_contact_force_n"] - 1,
                       "sleeper_g_dt1e-6": fine["peak_sleeper_acceleration_g"],
                       "sleeper_g_dt1e-5": coarse["peak_sleeper_acceleration_g"]})
        print(f"  dt check {v:.0f} km/h: dt=1e-5 vs 1e-6 peak force {checks[-1]['relative_error'] * 100:+.2f} %")
    keys = list(rows[0].keys())
    save_json("sweeps.json", {"rows": rows, "dt_checks": checks})
    save_csv("sweeps.csv", rows, keys)
    plot(rows)


def plot(rows) -> None:
    styles = {("sharp", 110.7): ("tab:blue", "-"), ("rounded", 110.7): ("tab:blue", "--"),
              ("sharp", 0.0): ("tab:red", "-"), ("rounded", 0.0): ("tab:red", "--")}
    for sweep, xkey, xlabel, fname in (("speed", "speed_kmh", "speed [km/h] (100 mm flat)", "sweep_speed.png"),
                                       ("length", "flat_length_mm", "flat length [mm] (100 km/h)", "sweep_length.png")):
        fig, ax = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
        for (shape, mass), (color, ls) in styles.items():
            sel = sorted((r for r in rows if r["sweep"] == sweep and r["shape"] == shape
                          and r["contact_mass_kg"] == mass), key=lambda r: r[xkey])
            x = [r[xkey] for r in sel]
            lab = f"{shape}, {'m_c = 110.7 kg' if mass else 'wheelset in contact'}"
            ax[0, 0].plot(x, [r["peak_contact_force_n"] / 1e3 for r in sel], color=color, ls=ls, marker="o", ms=3, label=lab)
            ax[0, 1].plot(x, [r["dynamic_factor"] for r in sel], color=color, ls=ls, marker="o", ms=3, label=lab)
            ax[1, 0].plot(x, [r["longest_contact_loss_s"] * 1e3 for r in sel], color=color, ls=ls, marker="o", ms=3, label=lab)
            ax[1, 1].plot(x, [r["peak_sleeper_acceleration_g"] for r in sel], color=color, ls=ls, marker="o", ms=3, label=lab)
        ax[0, 0].plot([100], [1000], "r*", ms=10, label="paper (100 km/h, 100 mm)")
        ax[0, 1].plot([100], [10], "r*", ms=10)
        ax[1, 1].plot([100], [410], "r*", ms=10, label="paper")
        ax[0, 0].set_ylabel("peak contact force [kN]")
        ax[0, 1].set_ylabel("dynamic factor peak / static")
        ax[1, 0].set_ylabel("longest contact loss [ms]")
        ax[1, 1].set_ylabel("peak sleeper acceleration [g]")
        for a in ax.ravel():
            a.grid(alpha=0.3)
        for a in ax[1]:
            a.set_xlabel(xlabel)
        ax[0, 0].legend(fontsize=7)
        save_fig(fig, f"{sweep} sweep (dt = 1e-5)", fname, dpi=100)


if __name__ == "__main__":
    main()
