"""Shared helpers of the validation scripts (run by hand, see docs/validation.md).

Each run goes through the public core API (`load_scenario` + `Simulation`), on the paper scenario
`msgs_config/scenarios/paper_2014.yaml` with `--set`-style overrides.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
# RAILSIM_CORE: a tree holding railsim_node/ (e.g. `git archive HEAD` unpacked) when the working
# tree's core is being edited; default: this repository.
CORE = Path(os.environ.get("RAILSIM_CORE", REPO))
sys.path.insert(0, str(CORE))
FIG_DIR = REPO / "docs" / "figures"
FIG_DIR.mkdir(parents=True, exist_ok=True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")

from railsim_node.sim import Simulation, load_scenario  # noqa: E402

G = 9.80665
# The short form used by the parameter study and the sweeps: same physics, earlier impact.
EARLY = ["wheel.first_flat_contact_time_s=0.01", "solver.duration_s=0.02"]


def run(overrides: list[str], rate_hz: float | None = None, label: str = "",
        field_rate_hz: float = 0.0) -> tuple[dict, object, Simulation]:
    """One simulation; returns (summary + impact metrics, sample block, simulation)."""
    ov = list(overrides)
    if rate_hz is not None:
        ov.append(f"output.rate_hz={rate_hz}")
    ov.append(f"output.field_rate_hz={field_rate_hz}")
    sc = load_scenario(None, ov)
    t0 = time.perf_counter()
    sim = Simulation(sc)
    block = sim.run()
    s = sim.summary()
    s.update(impact_metrics(sim, block))
    s["overrides"] = overrides
    s["wall_total_s"] = time.perf_counter() - t0
    if label:
        print(f"  {label:<44s} F_peak {s['peak_contact_force_n'] / 1e3:7.1f} kN  "
              f"a_sl {s['peak_sleeper_acceleration_g']:6.1f} g  loss {s['longest_contact_loss_s'] * 1e3:5.2f} ms  "
              f"({s['wall_total_s']:.1f} s)", flush=True)
    return s, block, sim


def impact_metrics(sim: Simulation, block) -> dict:
    """Timing of the first flat passage, from the sampled contact force (output rate)."""
    sc = sim.scenario
    t = block.time_s
    f = block.contact_normal_force_n[:, 0]
    w = sim.static_wheel_load_n[0]
    v = sc.vehicle.speed_m_s
    t_lead = sc.wheel.first_flat_contact_time_s
    out = {"first_flat_contact_time_s": t_lead, "speed_m_s": v}
    if not sc.wheel.flats:
        return out
    flat = sc.wheel.flats[0]
    r = sc.wheel.radius_m
    half = np.arcsin(flat.length_m / (2 * r)) if flat.shape == "sharp" else flat.length_m / (2 * r)
    out["flat_centre_time_s"] = t_lead + half * r / v  # flat centre at the bottom (rolling at V/R)
    out["flat_trailing_edge_time_s"] = t_lead + 2 * half * r / v
    out["half_flat_time_s"] = half * r / v  # L/(2V) on the arc
    after = t >= t_lead - 0.002
    # Unloading starts: force first drops 5 % below static near the flat.
    drop = np.nonzero(after & (f < 0.95 * w))[0]
    if drop.size == 0:
        return out
    i0 = drop[0]
    out["unloading_start_s"] = float(t[i0])
    zero = np.nonzero((np.arange(t.size) >= i0) & (f <= 0.0))[0]
    ipk = i0 + int(np.argmax(f[i0:]))
    if zero.size and zero[0] < ipk:
        # flight: first sample without contact to the last one before the big impact (a contact
        # blip of a few steps inside the flight is ignored)
        iz = zero[0]
        last = zero[zero < ipk][-1]
        out["first_loss_start_s"] = float(t[iz])
        out["first_recontact_s"] = float(t[last + 1])
        # closing speed of the body in contact onto the rail at touch-down (down positive)
        rel_v = block.vehicle_velocity_m_s[:, 0, 3] - block.rail_velocity_m_s[:, 0]
        out["impact_velocity_m_s"] = float(rel_v[last + 1])
        out["contact_body_drop_m"] = float(block.vehicle_displacement_m[last + 1, 0, 3]
                                           - block.vehicle_displacement_m[0, 0, 3])
    # First impact pulse: the first local maximum above 1.5 W after the unloading.
    over = np.nonzero((np.arange(t.size) > i0) & (f > 1.5 * w))[0]
    if over.size:
        j = over[0]
        while j + 1 < t.size and f[j + 1] >= f[j]:
            j += 1
        out["first_impact_peak_n"] = float(f[j])
        out["first_impact_peak_time_s"] = float(t[j])
        # pulse above static load around the peak
        lo = j
        while lo > 0 and f[lo - 1] > w:
            lo -= 1
        hi = j
        while hi + 1 < t.size and f[hi + 1] > w:
            hi += 1
        out["impact_pulse_above_static_s"] = float(t[hi] - t[lo])
        out["impact_pulse_start_s"] = float(t[lo])
        out["impact_pulse_end_s"] = float(t[hi])
        # half-maximum width of the force increment over static
        half_level = w + 0.5 * (f[j] - w)
        lo2, hi2 = j, j
        while lo2 > 0 and f[lo2 - 1] > half_level:
            lo2 -= 1
        while hi2 + 1 < t.size and f[hi2 + 1] > half_level:
            hi2 += 1
        out["impact_pulse_fwhm_s"] = float(t[hi2] - t[lo2])
        # whole disturbance: unloading start to end of the impact pulse
        out["flat_event_duration_s"] = float(t[hi] - t[i0])
    return out


def core_version() -> str:
    """Git commit of the core used (RAILSIM_CORE_COMMIT if set, else HEAD of this repository)."""
    if os.environ.get("RAILSIM_CORE_COMMIT"):
        return os.environ["RAILSIM_CORE_COMMIT"]
    try:
        return subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def save_fig(fig, title: str, name: str, dpi: int = 100) -> None:
    """Title, lay out and write a matplotlib figure into docs/figures/, then close it."""
    import matplotlib.pyplot as plt
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(FIG_DIR / name, dpi=dpi)
    plt.close(fig)
    print(f"wrote docs/figures/{name}")


def save_json(name: str, data) -> Path:
    if isinstance(data, dict):
        data = {"core_commit": core_version(), **data}
    path = FIG_DIR / name
    path.write_text(json.dumps(data, indent=1, default=_plain) + "\n")
    print(f"wrote {path.relative_to(REPO)}")
    return path


def save_csv(name: str, rows: list[dict], keys: list[str]) -> Path:
    path = FIG_DIR / name
    with path.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        wr.writeheader()
        for r in rows:
            wr.writerow({k: _fmt(r.get(k)) for k in keys})
    print(f"wrote {path.relative_to(REPO)}")
    return path


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def _plain(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def compact(s: dict) -> dict:
    """The figures worth keeping of one run."""
    keys = ["static_wheel_load_n", "peak_contact_force_n", "peak_contact_force_time_s",
            "longest_contact_loss_s", "total_contact_loss_s", "peak_sleeper_acceleration_g",
            "peak_sleeper_acceleration_time_s", "static_rail_deflection_m", "peak_rail_deflection_m",
            "flat_depth_m", "dt_s", "sim_time_s", "wall_time_s", "newton_iterations_max",
            "first_flat_contact_time_s", "flat_centre_time_s", "flat_trailing_edge_time_s", "half_flat_time_s",
            "unloading_start_s", "first_loss_start_s", "first_recontact_s", "impact_velocity_m_s", "contact_body_drop_m", "first_impact_peak_n",
            "first_impact_peak_time_s", "impact_pulse_above_static_s", "impact_pulse_start_s",
            "impact_pulse_end_s", "impact_pulse_fwhm_s", "flat_event_duration_s", "overrides"]
    return {k: s[k] for k in keys if k in s}
