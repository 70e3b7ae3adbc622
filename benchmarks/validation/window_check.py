"""Item 4 of docs/validation.md: is the moving track window long enough (end reflections)?

    .venv/bin/python benchmarks/validation/window_check.py

The paper case (0.12 s, first flat contact at 0.08302 s) with track.window_sleepers 24/30/40/60/100
and track.reduction none / craig_bampton, at dt = 1e-5 (and the 40 and 100 sleeper windows also at
dt = 1e-6). The histories of the contact force and of sleeper 4's acceleration (the sleeper nearest
the impact) are compared with those of the longest full-FE window (100 sleepers, reduction none) at
the same dt: max |x - x_ref| over the run / max |x_ref|. Writes docs/figures/window_check.json and
window_check.png. ~3 min.
"""

from __future__ import annotations

import numpy as np

from common import G, run, save_fig, save_json

import matplotlib.pyplot as plt

WINDOWS = (24, 30, 40, 60, 100)
REDUCTIONS = ("none", "craig_bampton")


def main() -> None:
    out = {}
    for dt, windows in ((1e-5, WINDOWS), (1e-6, (40, 100))):
        runs = {}
        for red in REDUCTIONS:
            for n in windows:
                s, b, sim = run([f"solver.dt_s={dt}", f"track.window_sleepers={n}", f"track.reduction={red}"],
                                rate_hz=1e5, label=f"dt={dt:g} window {n} {red}")
                runs[(n, red)] = (s, b.time_s.copy(), b.contact_normal_force_n[:, 0].copy(),
                                  b.sleeper_acceleration_m_s2[:, 0].copy(), sim.system.n_dofs)
        ref = runs[(100, "none")]
        rows = []
        for (n, red), (s, t, f, a, ndof) in runs.items():
            rows.append({"window_sleepers": n, "reduction": red, "dofs": ndof,
                         "peak_contact_force_n": s["peak_contact_force_n"],
                         "peak_sleeper_acceleration_g": s["peak_sleeper_acceleration_g"],
                         "force_history_max_dev": float(np.abs(f - ref[2]).max() / np.abs(ref[2]).max()),
                         "sleeper_acc_history_max_dev": float(np.abs(a - ref[3]).max() / np.abs(ref[3]).max()),
                         "peak_force_rel_dev": s["peak_contact_force_n"] / ref[0]["peak_contact_force_n"] - 1,
                         # before the flat arrives only the window shifts (one bay every 19.6 ms) differ
                         "force_dev_before_flat": float(np.abs(f - ref[2])[t < 0.0825].max() / np.abs(ref[2]).max()),
                         "force_dev_after_flat": float(np.abs(f - ref[2])[t >= 0.0825].max() / np.abs(ref[2]).max()),
                         "force_dev_max_time_s": float(t[np.argmax(np.abs(f - ref[2]))]),
                         "sleeper_acc_dev_before_flat": float(np.abs(a - ref[3])[t < 0.0825].max() / np.abs(ref[3]).max()),
                         "sleeper_acc_dev_after_flat": float(np.abs(a - ref[3])[t >= 0.0825].max() / np.abs(ref[3]).max()),
                         "sleeper_acc_dev_max_time_s": float(t[np.argmax(np.abs(a - ref[3]))]),
                         "wall_time_s": s["wall_time_s"]})
            print(f"    dt={dt:g} {n:3d} {red:13s}: force history dev {rows[-1]['force_history_max_dev'] * 100:.3f} %, "
                  f"sleeper acc. history dev {rows[-1]['sleeper_acc_history_max_dev'] * 100:.3f} % "
                  f"(max at {rows[-1]['force_dev_max_time_s'] * 1e3:.2f} / {rows[-1]['sleeper_acc_dev_max_time_s'] * 1e3:.2f} ms; "
                  f"before the flat {rows[-1]['force_dev_before_flat'] * 100:.3f} / {rows[-1]['sleeper_acc_dev_before_flat'] * 100:.3f} %)",
                  flush=True)
        out[f"dt_{dt:g}"] = rows
        if dt == 1e-5:
            plot(runs, ref)
    save_json("window_check.json", {"reference": "window_sleepers=100, reduction=none, same dt",
                                    "metric": "max |x - x_ref| / max |x_ref| over the 0.12 s run, 100 kHz samples",
                                    "results": out})


def plot(runs, ref) -> None:
    fig, ax = plt.subplots(2, 2, figsize=(12, 7))
    t = ref[1] * 1e3
    m = (ref[1] > 0.082) & (ref[1] < 0.095)
    for (n, red), (s, tt, f, a, _) in sorted(runs.items()):
        if red != "none":
            continue
        ax[0, 0].plot(t[m], f[m] / 1e3, lw=0.8, label=f"{n} sleepers")
        ax[1, 0].plot(t[m], a[m] / G, lw=0.8, label=f"{n} sleepers")
    for (n, red), (s, tt, f, a, _) in sorted(runs.items()):
        if (n, red) == (100, "none"):
            continue
        ls = "-" if red == "none" else "--"
        ax[0, 1].semilogy(t, np.abs(f - ref[2]) / 1e3 + 1e-6, lw=0.6, ls=ls, label=f"{n} {red}")
        ax[1, 1].semilogy(t, np.abs(a - ref[3]) / G + 1e-9, lw=0.6, ls=ls, label=f"{n} {red}")
    ax[0, 0].set_ylabel("contact force [kN]")
    ax[1, 0].set_ylabel("sleeper 4 accel. [g]")
    ax[0, 1].set_ylabel("|F - F_ref| [kN]")
    ax[1, 1].set_ylabel("|a - a_ref| [g]")
    for a_ in ax.ravel():
        a_.grid(alpha=0.3)
        a_.set_xlabel("time [ms]")
    ax[0, 0].legend(fontsize=7)
    ax[0, 1].legend(fontsize=6, ncol=2)
    save_fig(fig, "Track window length and reduction vs 100 sleepers full FE (dt = 1e-5)", "window_check.png", dpi=100)


if __name__ == "__main__":
    main()
