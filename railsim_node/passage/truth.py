"""The ground truth of a train passage, one row per wheel: what a detection team scores its
software against, written as CSV text (`F.truth.csv`, the `/railsim/train/ground_truth` topic
and the MCAP attachment `ground_truth.csv` carry the same text).

Columns, SI units, the train's numbering (wheel 0 leads):

    wheel, wagon, axle_in_wagon     indices, 0 first (one wheel per axle: the 1/8-car chain)
    offset_m                        the wheel's x relative to the leading wheel (<= 0)
    static_load_n                   on rigid supports: weights, payload share and extra_load_n
    payload_kg, extra_load_n        its wagon's payload, the wheel's extra static force
    n_flats                         flats on the wheel
    flat<k>_length_m, flat<k>_depth_m, flat<k>_shape, flat<k>_angle_deg
                                    its k-th flat (k = 1 .. the most any wheel has, at least 1;
                                    empty where a wheel has fewer)
    first_flat_contact_time_s       sim time the first flat's leading edge is at the rail (empty: round)
    t_<instrument>_s                sim time the wheel centre is over the instrument (a shear
                                    bridge: its crib's middle; an accelerometer: its x; a sleeper
                                    instrument: that sleeper)

Passing times are kinematic, x(t) = vehicle.start_position_m + offset_m + speed t, as the core
moves every wheel.
"""

from __future__ import annotations

import csv
import io

from ..instruments.config import InstrumentConfig
from ..sim import Scenario
from ..sim.resolved_train import resolved_wheels


def instrument_positions_m(config: InstrumentConfig, scenario: Scenario) -> dict[str, float]:
    """World x of every instrument, by name (a shear bridge: the middle of its crib)."""
    spacing = scenario.track.sleeper_spacing_m
    out = {}
    for spec in config.instruments:
        if spec.kind == "shear_bridge":
            out[spec.name] = (spec.crib + 0.5) * spacing
        elif spec.kind == "rail_accelerometer":
            out[spec.name] = spec.x_m
        else:
            out[spec.name] = spec.sleeper * spacing
    return out


def truth_rows(scenario: Scenario, config: InstrumentConfig, plan=None) -> list[dict]:
    """One dict per wheel, the CSV's columns in order; with the passage's plan (PassagePlan), its
    wheel offsets and static loads (found wagon by wagon, the whole train's vehicle not built)."""
    if plan is None:
        wheels = resolved_wheels(scenario)
    else:
        wheels = resolved_wheels(scenario, plan.wheel_offset_m, plan.static_wheel_load_n)
    flat_slots = max([1] + [len(w.flats) for w in wheels])
    x0, speed = scenario.vehicle.start_position_m, scenario.vehicle.speed_m_s
    sites = instrument_positions_m(config, scenario)
    rows = []
    for w in wheels:
        row = {"wheel": w.index, "wagon": w.wagon, "axle_in_wagon": w.axle, "offset_m": w.offset_m,
               "static_load_n": w.static_load_n, "payload_kg": w.payload_kg, "extra_load_n": w.extra_load_n,
               "n_flats": len(w.flats)}
        for k in range(flat_slots):
            f = w.flats[k] if k < len(w.flats) else None
            row.update({f"flat{k + 1}_length_m": f.length_m if f else None,
                        f"flat{k + 1}_depth_m": f.depth_m if f else None,
                        f"flat{k + 1}_shape": f.shape if f else None,
                        f"flat{k + 1}_angle_deg": f.angle_deg if f else None})
        row["first_flat_contact_time_s"] = w.first_flat_contact_time_s if w.flats else None
        row.update({f"t_{name}_s": (x - x0 - w.offset_m) / speed for name, x in sites.items()})
        rows.append(row)
    return rows


def truth_csv(rows: list[dict]) -> str:
    """The rows as CSV text (floats as repr: exact; None as an empty field)."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return out.getvalue()
