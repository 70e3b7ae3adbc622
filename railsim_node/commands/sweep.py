"""`railsim simulate --sweep FILE`: many scenarios, in parallel, resumable.

Per case (sweep_spec.py) one MCAP recording (recordings/<id>.mcap) and one summary row. A row
is written (rows/<id>.json, atomically) only when its case has finished, and summary.csv,
summary.parquet and wheels.parquet (sweep_table.py) are rebuilt from the rows after every case; so an interrupted sweep, started again with the same
command, runs only the cases without a row (a half-written recording is overwritten). A case
that raises (e.g. a full disk) is reported, gets no row and so runs again next time; a solver
failure is a result (row status "failed").

Local: a pool of `--workers` processes (default: every core; 1 = in this process). Distributed:
`--scheduler tcp://HOST:PORT` submits each case to an existing Dask distributed scheduler; its
workers need railsim installed and must see the output folder (shared file system), since each
worker writes its case's recording; the rows are written here. Progress (cases done, failed, ETA)
on stderr when it is a terminal (progress.py); with Dask the dashboard's address is printed.
"""

from __future__ import annotations

import csv
import json
import os
import time
from concurrent.futures import as_completed
from pathlib import Path

from ..instruments import load_instruments, simulation_for
from ..sim import load_scenario
from ..sinks import execute, open_sinks
from ..workers import spawn_pool
from . import CommandError
from .outputs import check_directory_output
from .progress import CaseBar, wanted, write
from .sweep_spec import Case, Sweep, load_sweep
from .sweep_table import WHEEL_COLUMNS, typed_table, wheel_rows, write_parquet
from .workers import dask_client, default_workers

FIRST_COLUMNS = ["id", "name", "status", "error"]
FIGURES = ["static_wheel_load_n", "peak_contact_force_n", "peak_contact_force_time_s", "longest_contact_loss_s",
           "peak_sleeper_acceleration_g", "peak_rail_deflection_m", "detector_peak_load_n", "detector_peak_wheel",
           "detector_peak_time_s", "detector_dynamic_ratio", "detector_alarm_level_n", "detector_wheels_in_alarm",
           "detector_wheels_measured", "n_wheels", "dt_s", "sim_time_s", "steps", "wall_time_s", "recording"]


def _detector_columns(inst: dict | None) -> dict:
    if not inst:
        return {}
    measured = [w for w in inst["wheels"] if w["bridges_measured"]]
    if not measured:
        return {"detector_wheels_measured": 0}
    worst = max(measured, key=lambda w: w["peak_load_n"])
    return {"detector_peak_load_n": worst["peak_load_n"], "detector_peak_wheel": worst["wheel"],
            "detector_peak_time_s": worst["peak_time_s"], "detector_dynamic_ratio": worst["dynamic_ratio"],
            "detector_alarm_level_n": max(w["alarm_level_n"] for w in measured),
            "detector_wheels_in_alarm": sum(1 for w in measured if w["alarm_index"] > 0),
            "detector_wheels_measured": len(measured)}


def summary_row(case: Case, summary: dict) -> dict:
    row = {"id": case.id, "name": case.name, "status": "failed" if "error" in summary else "ok",
           "error": summary.get("error", ""), **case.params}
    row.update({k: summary[k] for k in FIGURES if k in summary})
    row["n_wheels"] = len(summary.get("wheels", [])) or 1
    row.update(_detector_columns(summary.get("instruments")))
    row["recording"] = case.recording or ""
    row["wheels"] = [{"id": case.id, "name": case.name, **w} for w in wheel_rows(summary)]  # wheels.parquet
    return row


def run_case(case: Case) -> dict:
    """Run one case to its end (in a worker process, local or Dask) and return its row."""
    scenario = load_scenario(case.scenario, case.overrides)
    config = load_instruments(case.instruments, case.instrument_set) if case.instruments else None
    final = Path(case.recording) if case.recording else None
    if scenario.train.layout == "train":  # a train's case is its whole passage, in this worker
        from .passage_run import run_passage_case
        if final:
            final.parent.mkdir(parents=True, exist_ok=True)
        return summary_row(case, run_passage_case(scenario, config, final))
    sim, iset = simulation_for(scenario, config)
    partial = final.with_name(final.stem + ".partial.mcap") if final else None
    if partial:
        partial.parent.mkdir(parents=True, exist_ok=True)
    summary = execute(sim, open_sinks(sim, mcap=partial, instruments=iset), instruments=iset)
    if partial:
        partial.replace(final)  # complete (also after a solver failure: the file holds the run so far)
    return summary_row(case, summary)


class SweepOutput:
    """rows/<id>.json per finished case; summary.csv, summary.parquet and wheels.parquet of all
    of them, rebuilt together from the rows (so a resumed sweep rewrites all three consistently)."""

    def __init__(self, sweep: Sweep):
        self.sweep = sweep
        self.dir = Path(sweep.out_dir)
        self.rows_dir = self.dir / "rows"
        self.rows_dir.mkdir(parents=True, exist_ok=True)
        (self.dir / "recordings").mkdir(exist_ok=True)
        (self.dir / "cases.json").write_text(json.dumps([c.as_dict() for c in sweep.cases], indent=1) + "\n")

    def done_ids(self) -> set[str]:
        return {p.stem for p in self.rows_dir.glob("*.json")}

    def add(self, row: dict) -> None:
        path = self.rows_dir / f"{row['id']}.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(row) + "\n")
        os.replace(tmp, path)  # a row is there whole or not at all
        self.write_summaries()

    def rows(self) -> list[dict]:
        """The finished rows of this sweep's cases, in case order."""
        ids = {c.id for c in self.sweep.cases}
        return [json.loads(p.read_text()) for p in sorted(self.rows_dir.glob("*.json")) if p.stem in ids]

    def write_summaries(self) -> list[Path]:
        rows = self.rows()
        columns = FIRST_COLUMNS + list(self.sweep.param_keys) + FIGURES
        wheels = [w for row in rows for w in row.get("wheels", [])]
        return [self._write_csv(rows, columns),
                write_parquet(typed_table(rows, columns), self.dir / "summary.parquet"),
                write_parquet(typed_table(wheels, WHEEL_COLUMNS), self.dir / "wheels.parquet")]

    def _write_csv(self, rows: list[dict], columns: list[str]) -> Path:
        path = self.dir / "summary.csv"
        tmp = path.with_suffix(".tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            w.writeheader()
            for row in rows:
                w.writerow({k: json.dumps(v) if isinstance(v, (list, dict)) else v for k, v in row.items()})
        os.replace(tmp, path)
        return path


def _report(out: SweepOutput, row: dict, done: int, total: int) -> None:
    peak = row.get("detector_peak_load_n", row.get("peak_contact_force_n", float("nan")))
    write(f"[{done}/{total}] {row['id']} {row['status']}: peak {peak / 1e3:.1f} kN "
          f"({row.get('wall_time_s', 0.0):.1f} s)" + (f" - {row['error']}" if row["error"] else ""))
    out.add(row)


def _run_local(pending: list[Case], workers: int, on_row, on_error) -> None:
    if workers <= 1 or len(pending) <= 1:
        for case in pending:
            try:
                row = run_case(case)
            except Exception as exc:  # noqa: BLE001  (one broken case must not end the sweep)
                on_error(case, exc)
            else:
                on_row(row)
        return
    with spawn_pool(min(workers, len(pending))) as pool:
        futures = {pool.submit(run_case, c): c for c in pending}
        try:
            _collect(as_completed(futures), futures, on_row, on_error)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _collect(done_iter, cases: dict, on_row, on_error) -> None:
    for fut in done_iter:
        try:
            row = fut.result()
        except Exception as exc:  # noqa: BLE001
            on_error(cases[fut], exc)
        else:
            on_row(row)


def _run_dask(pending: list[Case], address: str, on_row, on_error) -> None:
    with dask_client(address) as client:
        from distributed import as_completed as dask_completed
        futures = {client.submit(run_case, c, key=f"railsim-{c.id}", pure=False): c for c in pending}
        _collect(dask_completed(list(futures)), futures, on_row, on_error)


def run_sweep(args) -> int:
    if args.scenario or args.from_recording or args.overrides or args.mcap or args.rrd or args.instruments \
            or args.instrument_overrides:
        raise CommandError("--sweep: put scenario, set, instruments and recording choices in the sweep file "
                           "(--scenario, --set, --mcap, --rrd, --instruments are for single runs)")
    sweep = load_sweep(args.sweep, args.out)
    # resumable by design: the folder's rows and tables are this sweep's own, rewritten as it goes
    check_directory_output("--out", Path(sweep.out_dir), (), [args.sweep], overwrite=True)
    out = SweepOutput(sweep)
    done = out.done_ids()
    pending = [c for c in sweep.cases if c.id not in done]
    total = len(sweep.cases)
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else \
        f"{min(args.workers or default_workers(), max(len(pending), 1))} local worker(s)"
    print(f"sweep {sweep.name}: {total} cases, {total - len(pending)} already done, {len(pending)} to run "
          f"on {where}; output in {out.dir}", flush=True)
    count = [total - len(pending)]
    failed_before = sum(1 for row in out.rows() if row["status"] != "ok")
    bar = CaseBar(total, count[0], failed_before, wanted(args.progress))

    def on_row(row: dict) -> None:
        count[0] += 1
        _report(out, row, count[0], total)
        bar.case_done(failed=row["status"] != "ok")

    broken: list[str] = []

    def on_error(case: Case, exc: Exception) -> None:
        """No row: the case counts as not run, and runs again when the sweep is started again."""
        count[0] += 1
        broken.append(case.id)
        write(f"[{count[0]}/{total}] {case.id} error (not recorded as done): {type(exc).__name__}: "
              f"{str(exc).splitlines()[0] if str(exc) else ''}")
        bar.case_done(failed=True)

    started = time.perf_counter()
    try:
        if pending:
            if args.scheduler:
                _run_dask(pending, args.scheduler, on_row, on_error)
            else:
                _run_local(pending, args.workers or default_workers(), on_row, on_error)
    finally:
        bar.close()
    paths = out.write_summaries()
    failed = sum(1 for row in out.rows() if row["status"] != "ok") + len(broken)
    print(f"sweep {sweep.name}: {len(pending)} cases run in {time.perf_counter() - started:.1f} s; "
          f"summary {', '.join(str(p) for p in paths)}" + (f"; {failed} failed" if failed else ""))
    return 1 if failed else 0
