"""The sweep's results as typed Parquet tables (pyarrow), beside summary.csv:

    summary.parquet  one row per case: the columns of summary.csv, same order, same values
    wheels.parquet   one row per wheel of every case (a train has several): `id` and `name` of
                     the case, `wheel` (0 = the front one), the core's per-wheel figures, with
                     instruments the detector's per-wheel figures (`detector_...`) and, for a
                     train passage, its ground truth (`truth_...`: wagon, load, first flat)

    import pandas as pd
    cases = pd.read_parquet("sweeps/NAME/summary.parquet")
    wheels = pd.read_parquet("sweeps/NAME/wheels.parquet").merge(cases, on=["id", "name"])

Column types are fixed here, not guessed from the first row: counts and indices int64, figures
float64, flags bool, names and messages string. A scenario key of the sweep is int64 when every
case gives an integer, float64 when numbers, bool when booleans, else string (lists and
mappings as JSON text, as in the CSV). A value a case lacks (a detector figure without
instruments, a wheel no bridge measured) is null: pandas reads a float column's nulls as NaN and
an int column with nulls as float64 (`dtype_backend="numpy_nullable"` keeps it Int64)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

INT_COLUMNS = {"detector_peak_wheel", "detector_wheels_in_alarm", "detector_wheels_measured", "n_wheels", "steps",
               "wheel", "detector_alarm_index", "detector_bridges_measured", "truth_wagon", "truth_axle_in_wagon",
               "truth_n_flats"}
STRING_COLUMNS = {"id", "name", "status", "error", "recording", "detector_peak_bridge", "truth_flat1_shape"}
BOOL_COLUMNS = {"detector_complete"}

# per wheel: the core's figures (Simulation.summary()["wheels"]) and the detector's (WheelSummary)
CORE_WHEEL = ["offset_m", "static_wheel_load_n", "mean_contact_force_n", "peak_contact_force_n",
              "peak_contact_force_time_s", "longest_contact_loss_s", "total_contact_loss_s",
              "static_rail_deflection_m", "peak_rail_deflection_m"]
DETECTOR_WHEEL = ["static_load_n", "peak_load_n", "peak_time_s", "peak_bridge", "mean_load_n", "dynamic_ratio",
                  "alarm_level_n", "alarm_index", "bridges_measured", "complete"]
# a train passage's ground truth (passage/truth.py), its first flat only (the CSV has them all)
TRUTH_WHEEL = ["wagon", "axle_in_wagon", "payload_kg", "extra_load_n", "n_flats", "flat1_length_m", "flat1_depth_m",
               "flat1_shape", "flat1_angle_deg", "first_flat_contact_time_s"]
WHEEL_COLUMNS = ["id", "name", "wheel", *CORE_WHEEL, *(f"detector_{k}" for k in DETECTOR_WHEEL),
                 *(f"truth_{k}" for k in TRUTH_WHEEL)]


def wheel_rows(summary: dict) -> list[dict]:
    """One plain dict per wheel of a run's summary (core figures, detector figures prefixed)."""
    detector = {w["wheel"]: w for w in (summary.get("instruments") or {}).get("wheels", [])}
    truth = {w["wheel"]: w for w in summary.get("truth", [])}
    rows = []
    for w in summary.get("wheels", []):
        row = {"wheel": w["wheel"], **{k: w[k] for k in CORE_WHEEL}}
        row.update({f"detector_{k}": v for k, v in detector.get(w["wheel"], {}).items() if k in DETECTOR_WHEEL})
        row.update({f"truth_{k}": v for k, v in truth.get(w["wheel"], {}).items() if k in TRUTH_WHEEL})
        rows.append(row)
    return rows


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def column_type(name: str, values: list) -> pa.DataType:
    if name in INT_COLUMNS:
        return pa.int64()
    if name in STRING_COLUMNS:
        return pa.string()
    if name in BOOL_COLUMNS:
        return pa.bool_()
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if present and all(_is_int(v) for v in present):
        return pa.int64()
    if all(_is_int(v) or isinstance(v, float) for v in present):
        return pa.float64()  # also a figure no case has (all null)
    return pa.string()


def typed_table(rows: list[dict], columns: list[str]) -> pa.Table:
    arrays = []
    for name in columns:
        values = [row.get(name) for row in rows]
        kind = column_type(name, values)
        if kind == pa.string():
            values = [v if v is None or isinstance(v, str) else json.dumps(v) for v in values]
        arrays.append(pa.array(values, type=kind))
    return pa.Table.from_arrays(arrays, names=columns)


def write_parquet(table: pa.Table, path: Path) -> Path:
    """Whole or not at all (written beside, then renamed), like summary.csv."""
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path
