"""Item 3 of docs/validation.md: speed sweep 20-160 km/h and flat-length sweep 20-100 mm.

    .venv/bin/python benchmarks/validation/sweeps.py
    .venv/bin/python benchmarks/validation/sweeps.py --contact-models [--workers 2]

The second form (issue 16) runs both contact models (point and sections) on a coarser grid and
puts the wayside detector's load beside the contact force: see `contact_model_sweep`.

The paper case with one change: speed (100 mm flat) or flat length (100 km/h); sharp and rounded
(cosine recess of the same length, chord depth) flats; with the default contact mass (110.7 kg on
k_bg12) and with the wheelset (640 kg) directly in contact (contact_mass_kg = 0). dt = 1e-5, the
first flat contact at 0.01 s, duration long enough for the flat to pass plus 15 ms. Spot checks at
dt = 1e-6. Writes docs/figures/sweeps.json/.csv and sweep_speed.png, sweep_length.png. ~2 min.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor

from common import run, save_csv, save_fig, save_json

import matplotlib.pyplot as plt

from railsim_node.instruments import instrumented_simulation, load_instruments
from railsim_node.sim import load_scenario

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


# --- both contact models, with the detector (issue 16) ----------------------------------------

CM_SPEEDS = list(range(20, 161, 20))
CM_LENGTHS_MM = list(range(20, 101, 20))
CM_MODELS = ("point", "sections")
FLAT_CENTRE_X_M = 2.40  # mid-crib 4 of msgs_config/instruments.yaml's site (cribs 1-5, 0.59-3.21 m)
SITE_LEFT_X_M = 3.30  # past the site's last gauge: the detector's pass is complete


def cm_overrides(speed_kmh: float, length_m: float, shape: str, model: str) -> list[str]:
    """The paper's case at dt 1e-5, the flat's centre reaching the rail mid-crib 4, run until the
    wheel has left the site."""
    v = speed_kmh / 3.6
    return [f"vehicle.speed_kmh={speed_kmh}", f"contact.model={model}",
            f"wheel.flats=[{{length_m: {length_m}, angle_deg: 0.0, shape: {shape}, depth_m: 0.0}}]",
            f"wheel.first_flat_contact_time_s={(FLAT_CENTRE_X_M - length_m / 2) / v:.6f}",
            f"solver.duration_s={SITE_LEFT_X_M / v:.6f}", "solver.dt_s=1e-5", "output.field_rate_hz=0"]


def cm_one(case: tuple) -> dict:
    sweep, speed, length, shape, model = case
    sim, iset = instrumented_simulation(load_scenario(None, cm_overrides(speed, length, shape, model)),
                                        load_instruments(None))
    total = int(round(sim.scenario.solver.duration_s / sim.dt_s))
    while sim.steps < total:
        iset.process(sim.step(min(20000, total - sim.steps)))
    s, detector = sim.summary(), iset.summary()["wheels"][0]
    row = {"sweep": sweep, "speed_kmh": speed, "flat_length_mm": length * 1e3, "shape": shape, "model": model,
           "peak_contact_force_n": s["peak_contact_force_n"], "detector_peak_load_n": detector["peak_load_n"],
           "detector_bridge": detector["peak_bridge"], "detector_complete": detector["complete"],
           "longest_contact_loss_s": s["longest_contact_loss_s"],
           "peak_sleeper_acceleration_g": s["peak_sleeper_acceleration_g"],
           "static_wheel_load_n": s["static_wheel_load_n"], "wall_time_s": s["wall_time_s"]}
    print(f"  {sweep}: {speed:.0f} km/h, {length * 1e3:.0f} mm {shape}, {model:<8s} F {row['peak_contact_force_n'] / 1e3:6.1f} kN"
          f"  detector {row['detector_peak_load_n'] / 1e3:6.1f} kN ({row['detector_bridge']})", flush=True)
    return row


def contact_model_sweep(workers: int) -> None:
    cases = [("speed", float(v), 0.1, shape, model) for shape in SHAPES for model in CM_MODELS for v in CM_SPEEDS]
    cases += [("length", 100.0, mm / 1e3, shape, model) for shape in SHAPES for model in CM_MODELS
              for mm in CM_LENGTHS_MM]
    print(f"contact-model sweeps: {len(cases)} runs on {workers} workers", flush=True)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(cm_one, cases))
    save_json("sweeps_contact_models.json", {"rows": rows})
    save_csv("sweeps_contact_models.csv", rows, list(rows[0].keys()))
    plot_contact_models(rows)


def plot_contact_models(rows) -> None:
    styles = {("point", "sharp"): ("tab:red", "-"), ("point", "rounded"): ("tab:red", "--"),
              ("sections", "sharp"): ("tab:blue", "-"), ("sections", "rounded"): ("tab:blue", "--")}
    fig, ax = plt.subplots(2, 2, figsize=(12, 8))
    for col, (sweep, xkey, xlabel) in enumerate((("speed", "speed_kmh", "speed [km/h] (100 mm flat)"),
                                                 ("length", "flat_length_mm", "flat length [mm] (100 km/h)"))):
        for (model, shape), (color, ls) in styles.items():
            sel = sorted((r for r in rows if r["sweep"] == sweep and r["model"] == model and r["shape"] == shape),
                         key=lambda r: r[xkey])
            x = [r[xkey] for r in sel]
            ax[0, col].plot(x, [r["peak_contact_force_n"] / 1e3 for r in sel], color=color, ls=ls, marker="o", ms=3,
                            label=f"{model}, {shape}")
            ax[1, col].plot(x, [r["detector_peak_load_n"] / 1e3 for r in sel], color=color, ls=ls, marker="s", ms=3,
                            label=f"{model}, {shape}")
        ax[0, col].set_ylabel("peak contact force [kN]")
        ax[1, col].set_ylabel("detector peak load (shear bridges) [kN]")
        ax[1, col].set_xlabel(xlabel)
    for a in ax.ravel():
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    save_fig(fig, "Point and sectional contact: contact force and the detector's load (dt = 1e-5)",
             "sweeps_contact_models.png")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--contact-models", action="store_true", help="both contact models, with the detector")
    parser.add_argument("--workers", type=int, default=2, help="processes for --contact-models")
    args = parser.parse_args()
    if args.contact_models:
        contact_model_sweep(args.workers)
    else:
        main()
