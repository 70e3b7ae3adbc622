"""Item 1 of docs/validation.md: the paper's case (100 km/h, 100 mm sharp flat, Tab. 1).

    .venv/bin/python benchmarks/validation/paper_case.py

Runs the default scenario (solver.duration_s = 0.12, first flat contact at 0.08302 s) at
dt = 1e-6 (the paper's step) and 1e-5, observing sleepers 1..8 (the default observed one is 4,
the nearest to the first flat contact). Writes docs/figures/paper_case.json and the Fig. 4-7 style
plots paper_fig4_rail.png, paper_fig5_penetration.png, paper_fig6_force.png, paper_fig7_sleeper_soil.png.
"""

from __future__ import annotations

import numpy as np

from common import G, compact, run, save_fig, save_json

import matplotlib.pyplot as plt

OBSERVED = list(range(1, 9))
PAPER = {"peak_contact_force_n": 1.0e6, "hit_duration_s": 1.91e-3, "first_contact_window_s": [0.08302, 0.08493],
         "peak_sleeper_acceleration_g": 410.0, "static_wheel_load_n": 1.0e5}
T_WIN = (0.0815, 0.0885)


def main() -> None:
    results, blocks, sims = {}, {}, {}
    for dt, rate in ((1e-6, 1e6), (1e-5, 1e5)):
        print(f"paper case, dt = {dt:g} s ...", flush=True)
        s, b, sim = run([f"solver.dt_s={dt}", f"output.observed_sleepers={OBSERVED}"], rate_hz=rate,
                        label=f"dt={dt:g}", field_rate_hz=1e5)
        s.update(pad_forces(b, sim))
        # Peak sleeper acceleration per observed sleeper (output rate = every step here).
        per = np.abs(b.sleeper_acceleration_m_s2).max(axis=0) / G
        s["observed_sleepers"] = OBSERVED
        s["peak_acceleration_per_observed_sleeper_g"] = per.tolist()
        s["peak_soil_acceleration_per_layer_g_at_default_sleeper"] = (
            np.abs(b.soil_acceleration_m_s2[:, OBSERVED.index(4), :])
            .max(axis=0) / G).tolist()
        s["default_observed_sleeper"] = 4
        s["peak_sleeper_acceleration_default_sleeper_g"] = float(per[OBSERVED.index(4)])
        s["impact_x_m"] = float(np.interp(s["peak_contact_force_time_s"], b.time_s, b.wheel_position_m[:, 0]))
        s["sleeper_spacing_m"] = sim.system.bay_m
        key = f"dt_{dt:g}"
        results[key] = {**compact(s), **{k: s[k] for k in s if k.startswith(("observed", "peak_acc", "peak_soil",
                                                                           "default_", "impact_x", "sleeper_sp", "pad_force"))}}
        blocks[key], sims[key] = b, sim
    a, b5 = results["dt_1e-06"], results["dt_1e-05"]
    err = {k: (b5[k] - a[k]) / a[k] for k in ("peak_contact_force_n", "peak_sleeper_acceleration_g",
                                             "longest_contact_loss_s", "peak_rail_deflection_m")}
    save_json("paper_case.json", {"paper": PAPER, "ours": results, "relative_error_dt1e-5_vs_1e-6": err})
    plots(blocks["dt_1e-06"], sims["dt_1e-06"], blocks["dt_1e-05"])


def pad_forces(b, sim) -> dict:
    """Peak pad force (k_pad and C_pad on rail-over-sleeper minus sleeper motion) per sleeper, from
    the whole-track snapshots at 100 kHz, and the peak acceleration of sleeper 4 it implies."""
    f = b.fields
    pad = sim.scenario.track.pad
    e = sim.scenario.track.elements_per_bay
    first = f.first_sleeper
    out = {}
    for sl in (3, 4, 5):
        j = sl - first
        ok = (j >= 0) & (j < f.sleeper_displacement_m.shape[1])
        rows = np.nonzero(ok)[0]
        rel = f.rail_deflection_m[rows, j[rows] * e] - f.sleeper_displacement_m[rows, j[rows]]
        vel = np.gradient(rel, f.time_s[rows])
        force = pad.stiffness_n_m * rel + pad.damping_n_s_m * vel
        static = pad.stiffness_n_m * rel[0]
        out[f"pad_force_peak_sleeper{sl}_n"] = float(force.max())
        out[f"pad_force_static_sleeper{sl}_n"] = float(static)
    return out


def _mark(ax, sim):
    t0 = sim.scenario.wheel.first_flat_contact_time_s
    ax.axvspan(0.08302 * 1e3, 0.08493 * 1e3, color="orange", alpha=0.15, lw=0, label="paper: first flat contact")
    ax.axvline(t0 * 1e3, color="grey", lw=0.6, ls=":")
    ax.grid(alpha=0.3)


def plots(b, sim, b5) -> None:
    t = b.time_s * 1e3
    m = (b.time_s >= T_WIN[0]) & (b.time_s <= T_WIN[1])
    m5 = (b5.time_s >= T_WIN[0]) & (b5.time_s <= T_WIN[1])
    t5 = b5.time_s * 1e3

    # Fig. 4: rail under the wheel centre (down positive, as in the core).
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for axi, arr, arr5, lab in ((ax[0], b.rail_deflection_m[:, 0] * 1e3, b5.rail_deflection_m[:, 0] * 1e3, "deflection [mm]"),
                               (ax[1], b.rail_velocity_m_s[:, 0], b5.rail_velocity_m_s[:, 0], "velocity [m/s]"),
                               (ax[2], b.rail_acceleration_m_s2[:, 0] / G, b5.rail_acceleration_m_s2[:, 0] / G, "acceleration [g]")):
        axi.plot(t[m], arr[m], lw=0.8, label="dt = 1e-6")
        axi.plot(t5[m5], arr5[m5], lw=0.8, ls="--", label="dt = 1e-5")
        axi.set_ylabel(lab)
        _mark(axi, sim)
    ax[0].legend(fontsize=8)
    ax[-1].set_xlabel("time [ms]")
    save_fig(fig, "Rail under the wheel centre (down positive) - cf. paper Fig. 4", "paper_fig4_rail.png", dpi=110)

    # Fig. 5: penetration. The core's penetration_m is the largest section penetration, whose time
    # derivatives carry a sawtooth from the 1 mm sections (the flat's corner moves from section to
    # section); so the derivatives shown are those of the wheel-rail approach u_c - w_rail(x_wheel)
    # (contact-body minus rail motion under the wheel centre, exact velocities and accelerations),
    # which differs from the penetration by the flat's geometry only.
    in_contact = b.contact_normal_force_n[:, 0] > 0
    pen_plot = np.where(in_contact, b.penetration_m[:, 0], np.nan)
    approach = b.vehicle_displacement_m[:, 0, 3] - b.rail_deflection_m[:, 0]
    d1 = b.vehicle_velocity_m_s[:, 0, 3] - b.rail_velocity_m_s[:, 0]
    d2 = b.vehicle_acceleration_m_s2[:, 0, 3] - b.rail_acceleration_m_s2[:, 0]
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax[0].plot(t[m], pen_plot[m] * 1e6, lw=0.8, label="largest section penetration (in contact)")
    ax[0].plot(t[m], (approach[m] - approach[0]) * 1e6, lw=0.8, label="approach u_c - w_rail, from static")
    ax[0].set_ylabel("[um]")
    ax[0].legend(fontsize=8)
    ax[1].plot(t[m], d1[m], lw=0.8)
    ax[1].set_ylabel("approach rate [m/s]")
    ax[2].plot(t[m], d2[m] / G, lw=0.8)
    ax[2].set_ylabel("approach accel. [g]")
    for axi in ax:
        _mark(axi, sim)
    ax[-1].set_xlabel("time [ms]")
    save_fig(fig, "Penetration and wheel-rail approach (down positive), dt = 1e-6 - cf. paper Fig. 5", "paper_fig5_penetration.png", dpi=110)

    # Fig. 6: contact force, whole run and zoom.
    fig, ax = plt.subplots(2, 1, figsize=(8, 7))
    ax[0].plot(t, b.contact_normal_force_n[:, 0] / 1e3, lw=0.6, label="dt = 1e-6")
    ax[0].set_xlabel("time [ms]")
    ax[0].set_ylabel("F_z [kN]")
    ax[0].axhline(1000, color="r", lw=0.8, ls="--", label="paper peak ~1.0 MN")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3)
    ax[1].plot(t[m], b.contact_normal_force_n[m, 0] / 1e3, lw=0.8, label="dt = 1e-6")
    ax[1].plot(t5[m5], b5.contact_normal_force_n[m5, 0] / 1e3, lw=0.8, ls="--", label="dt = 1e-5")
    ax[1].axhline(1000, color="r", lw=0.8, ls="--")
    ax[1].axhline(sim.static_wheel_load_n[0] / 1e3, color="k", lw=0.5)
    _mark(ax[1], sim)
    ax[1].legend(fontsize=8)
    ax[1].set_xlabel("time [ms]")
    ax[1].set_ylabel("F_z [kN]")
    save_fig(fig, "Wheel-rail normal force - cf. paper Fig. 6", "paper_fig6_force.png", dpi=110)

    # Fig. 7: sleeper 4 (nearest the first flat contact) and its 3 soil masses; plus the other sleepers.
    k = OBSERVED.index(4)
    fig, ax = plt.subplots(5, 1, figsize=(8, 11), sharex=True)
    ax[0].plot(t[m], b.sleeper_acceleration_m_s2[m, k] / G, lw=0.8)
    ax[0].set_ylabel("sleeper 4 [g]")
    for layer in range(3):
        ax[1 + layer].plot(t[m], b.soil_acceleration_m_s2[m, k, layer] / G, lw=0.8)
        ax[1 + layer].set_ylabel(f"soil layer {layer + 1} [g]")
    for j, sl in enumerate(OBSERVED):
        if 2 <= sl <= 6:
            ax[4].plot(t[m], b.sleeper_acceleration_m_s2[m, j] / G, lw=0.7, label=f"sleeper {sl}")
    ax[4].set_ylabel("sleepers [g]")
    ax[4].legend(fontsize=7, ncol=5)
    for axi in ax:
        _mark(axi, sim)
    ax[-1].set_xlabel("time [ms]")
    save_fig(fig, "Accelerations (down positive), dt = 1e-6 - cf. paper Fig. 7 (paper: sleeper 410 g)", "paper_fig7_sleeper_soil.png", dpi=110)


if __name__ == "__main__":
    main()
