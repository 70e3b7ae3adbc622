"""Item 2 of docs/validation.md: which open choices move which result.

    .venv/bin/python benchmarks/validation/parameter_study.py

Every run is the paper case (100 km/h, 100 mm sharp flat, Tab. 1) at dt = 1e-5 with the first
flat contact moved to t = 0.01 s and solver.duration_s = 0.02 (same physics, earlier impact),
changing one value at a time. Writes docs/figures/parameter_study.json/.csv and
parameter_study.png. About 1-2 minutes.
"""

from __future__ import annotations

import numpy as np

from common import EARLY, G, run, save_csv, save_fig, save_json

import matplotlib.pyplot as plt

BASE = EARLY + ["solver.dt_s=1e-5"]
BAY_TIME = 0.5435 / (100 / 3.6)

# (parameter, value label, overrides); the first entry of each group is the default where it exists.
STUDY = [
    ("solver.dt_s", "1e-5 (study)", []),
    ("solver.dt_s", "1e-6", ["solver.dt_s=1e-6"]),
    ("vehicle.contact_mass_kg", "110.7 (default)", []),
    ("vehicle.contact_mass_kg", "0 (wheelset 640 kg in contact)", ["vehicle.contact_mass_kg=0"]),
    ("vehicle.contact_mass_kg", "50", ["vehicle.contact_mass_kg=50"]),
    ("vehicle.contact_mass_kg", "250", ["vehicle.contact_mass_kg=250"]),
    ("vehicle.contact_mass_kg", "110.7, k_bg12 x10 (560 MN/m)", ["vehicle.wheel_stiffness_n_m=560e6"]),
    ("vehicle.contact_mass_kg", "110.7, k_bg12 x100 (5.6 GN/m)", ["vehicle.wheel_stiffness_n_m=5.6e9"]),
    ("rail.head_transverse_radius_m", "0.5 (default)", []),
    ("rail.head_transverse_radius_m", "0.3", ["rail.head_transverse_radius_m=0.3"]),
    ("rail.head_transverse_radius_m", "0.15", ["rail.head_transverse_radius_m=0.15"]),
    ("rail.head_transverse_radius_m", "10 (nearly flat crown)", ["rail.head_transverse_radius_m=10"]),
    ("contact.linear_damping_n_s_m", "44.2e3 (Tab. 1 C_bg1)", []),
    ("contact.linear_damping_n_s_m", "0", ["contact.linear_damping_n_s_m=0"]),
    ("contact.linear_damping_n_s_m", "200e3", ["contact.linear_damping_n_s_m=200e3"]),
    ("contact.restitution", "0.65 (Tab. 1)", []),
    ("contact.restitution", "1.0 (no hysteresis)", ["contact.restitution=1.0"]),
    ("contact.restitution", "0.3", ["contact.restitution=0.3"]),
    ("contact.restitution", "0.65, C_bg1 = 0", ["contact.linear_damping_n_s_m=0"]),
    ("contact.restitution", "1.0, C_bg1 = 0 (undamped contact)", ["contact.restitution=1.0",
                                                                  "contact.linear_damping_n_s_m=0"]),
    ("rail.beam_theory", "euler_bernoulli (default)", []),
    ("rail.beam_theory", "timoshenko", ["rail.beam_theory=timoshenko"]),
    ("track.soil.shear_coupling", "true (default)", []),
    ("track.soil.shear_coupling", "false", ["track.soil.shear_coupling=false"]),
    ("wheel.harmonics", "1024 (default)", []),
    ("wheel.harmonics", "64", ["wheel.harmonics=64"]),
    ("wheel.harmonics", "128", ["wheel.harmonics=128"]),
    ("wheel.harmonics", "256", ["wheel.harmonics=256"]),
    ("wheel.harmonics", "512", ["wheel.harmonics=512"]),
    ("wheel.harmonics", "2048", ["wheel.harmonics=2048"]),
    ("wheel.harmonics", "4096", ["wheel.harmonics=4096"]),
    ("wheel.flats[0].shape", "sharp (default)", []),
    ("wheel.flats[0].shape", "rounded, same length, chord depth 2.53 mm",
     ["wheel.flats=[{length_m: 0.1, angle_deg: 0.0, shape: rounded, depth_m: 0.0}]"]),
    ("wheel.flats[0].shape", "rounded, length 0.2 m, depth 2.53 mm",
     ["wheel.flats=[{length_m: 0.2, angle_deg: 0.0, shape: rounded, depth_m: 0.00253}]"]),
    ("solver.hht_alpha", "-0.05 (default)", []),
    ("solver.hht_alpha", "0 (trapezoidal)", ["solver.hht_alpha=0"]),
    ("solver.hht_alpha", "-0.1", ["solver.hht_alpha=-0.1"]),
    ("solver.hht_alpha", "-0.3", ["solver.hht_alpha=-0.3"]),
    ("contact.section_length_m", "1e-3 (default)", []),
    ("contact.section_length_m", "0.5e-3", ["contact.section_length_m=0.5e-3"]),
    ("contact.section_length_m", "2e-3", ["contact.section_length_m=2e-3"]),
    ("track.elements_per_bay", "10 (paper)", []),
    ("track.elements_per_bay", "20", ["track.elements_per_bay=20"]),
    ("vehicle.wheel_spin_inertia_kg_m2", "35 (default)", []),
    ("vehicle.wheel_spin_inertia_kg_m2", "friction 0 (no creep force)", ["contact.friction_coefficient=0"]),
    # Not open choices (Tab. 1 values), to show what the sleeper acceleration depends on:
    ("track.pad.stiffness_n_m (Tab. 1, sensitivity only)", "140e6 (Tab. 1)", []),
    ("track.pad.stiffness_n_m (Tab. 1, sensitivity only)", "1.4e9 (x10)", ["track.pad.stiffness_n_m=1.4e9"]),
    ("track.pad.stiffness_n_m (Tab. 1, sensitivity only)", "1e10 (x71, nearly rigid)", ["track.pad.stiffness_n_m=1e10"]),
]
# Where the impact falls within a sleeper bay (the first flat contact moved by fractions of a bay).
POSITION = [(f"+{k}/5 bay", k * BAY_TIME / 5) for k in range(5)]


def main() -> None:
    rows = []
    cache = {}
    print(f"parameter study: {len(STUDY) + len(POSITION)} runs at dt = 1e-5 (first flat contact 0.01 s)", flush=True)
    for param, label, ov in STUDY:
        key = tuple(ov)
        if key not in cache:
            s, b, sim = run(BASE + ov, rate_hz=1e5, label=f"{param} = {label}")
            obs = float(np.abs(b.sleeper_acceleration_m_s2).max() / G)
            cache[key] = (s, obs, int(sim.observed_sleepers[0]))
        s, obs, obs_id = cache[key]
        rows.append(_row(param, label, ov, s, obs, obs_id))
    for label, shift in POSITION:
        t0 = 0.01 + shift
        ov = [f"wheel.first_flat_contact_time_s={t0}", f"solver.duration_s={t0 + 0.01}", "solver.dt_s=1e-5"]
        s, b, sim = run(ov, rate_hz=1e5, label=f"impact position {label}")
        x = float(np.interp(s["peak_contact_force_time_s"], b.time_s, b.wheel_position_m[:, 0]))
        row = _row("impact position in the bay", f"{label} (peak at x = {x:.3f} m, "
                   f"{(x / 0.5435) % 1:.2f} bay after a sleeper)", ov, s,
                   float(np.abs(b.sleeper_acceleration_m_s2).max() / G), int(sim.observed_sleepers[0]))
        rows.append(row)
    keys = ["parameter", "value", "peak_contact_force_n", "first_impact_peak_n", "peak_sleeper_acceleration_g",
            "observed_sleeper", "observed_sleeper_peak_acceleration_g", "longest_contact_loss_s",
            "impact_pulse_above_static_s", "impact_velocity_m_s", "first_recontact_s", "static_wheel_load_n", "static_rail_deflection_m",
            "peak_rail_deflection_m", "overrides"]
    save_json("parameter_study.json", {"base_overrides": BASE, "rows": rows})
    save_csv("parameter_study.csv", rows, keys)
    plot(rows)


def _row(param, label, ov, s, obs, obs_id) -> dict:
    return {"parameter": param, "value": label, "overrides": " ".join(ov),
            "peak_contact_force_n": s["peak_contact_force_n"],
            "first_impact_peak_n": s.get("first_impact_peak_n"),
            "peak_sleeper_acceleration_g": s["peak_sleeper_acceleration_g"],
            "observed_sleeper": obs_id, "observed_sleeper_peak_acceleration_g": obs,
            "longest_contact_loss_s": s["longest_contact_loss_s"],
            "impact_pulse_above_static_s": s.get("impact_pulse_above_static_s"),
            "impact_velocity_m_s": s.get("impact_velocity_m_s"),
            "first_recontact_s": s.get("first_recontact_s"),
            "static_wheel_load_n": s["static_wheel_load_n"],
            "static_rail_deflection_m": s["static_rail_deflection_m"],
            "peak_rail_deflection_m": s["peak_rail_deflection_m"]}


def plot(rows) -> None:
    base = rows[0]
    shown = [r for r in rows if r["overrides"] and r["parameter"] != "solver.dt_s"]
    labels = [f"{r['parameter'].split(' (')[0]} = {r['value']}" for r in shown]
    fig, ax = plt.subplots(1, 3, figsize=(15, 0.32 * len(shown) + 1.5), sharey=True)
    y = np.arange(len(shown))
    for axi, key, scale, unit, paper in ((ax[0], "peak_contact_force_n", 1e-3, "peak force [kN]", 1000),
                                         (ax[1], "peak_sleeper_acceleration_g", 1, "peak sleeper accel. [g]", 410),
                                         (ax[2], "longest_contact_loss_s", 1e3, "longest contact loss [ms]", None)):
        axi.barh(y, [r[key] * scale for r in shown], color="tab:blue", alpha=0.7)
        axi.axvline(base[key] * scale, color="k", lw=1, label="default")
        if paper:
            axi.axvline(paper, color="r", ls="--", lw=1, label="paper")
        axi.set_xlabel(unit)
        axi.grid(alpha=0.3, axis="x")
        axi.legend(fontsize=7)
    ax[0].set_yticks(y)
    ax[0].set_yticklabels(labels, fontsize=7)
    ax[0].invert_yaxis()
    save_fig(fig, "One change at a time from the default (100 km/h, 100 mm sharp flat, dt = 1e-5)", "parameter_study.png", dpi=100)


if __name__ == "__main__":
    main()
