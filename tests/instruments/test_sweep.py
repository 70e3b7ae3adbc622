"""railsim simulate --sweep: local processes, resuming after an interruption, Dask distributed."""

import csv
import json

import pytest
from mcap.reader import make_reader

from railsim_node.cli import main
from railsim_node.commands import sweep as sweep_mod

SWEEP = """name: tiny
set: [solver.dt_s=1e-5, solver.duration_s=0.004, vehicle.start_position_m=2.3]
instruments: default
instrument_set: [instruments.crib_4.noise_std=1e-7]
grid:
  vehicle.speed_kmh: [80, 120]
cases:
  - {name: round, wheel.flats: []}
  - {name: heavy, wheel.flats: [], vehicle.car_body_mass_kg: 12000}
"""


def _sweep_file(tmp_path, text=SWEEP):
    f = tmp_path / "sweep.yaml"
    f.write_text(text)
    return f


def _rows(out):
    with (out / "summary.csv").open() as f:
        return list(csv.DictReader(f))


def _topics(path):
    with path.open("rb") as f:
        return {c.topic for c in make_reader(f).get_summary().channels.values()}


def test_local_parallel(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "--sweep", str(_sweep_file(tmp_path)), "--out", str(out), "--workers", "2"]) == 0
    rows = _rows(out)
    assert [(r["name"], r["vehicle.speed_kmh"]) for r in rows] == [("round", "80"), ("round", "120"),
                                                                   ("heavy", "80"), ("heavy", "120")]
    assert all(r["status"] == "ok" for r in rows)
    by = {(r["name"], r["vehicle.speed_kmh"]): r for r in rows}
    # the heavier car body loads the wheel more, and the detector (the wheel sits in crib 4) sees it
    assert float(by[("heavy", "80")]["static_wheel_load_n"]) > float(by[("round", "80")]["static_wheel_load_n"])
    for r in rows:
        assert float(r["detector_peak_load_n"]) == pytest.approx(float(r["static_wheel_load_n"]), rel=0.05)
        assert "/railsim/instruments/crib_4/load" in _topics(out / "recordings" / f"{r['id']}.mcap")
    assert not list((out / "recordings").glob("*.partial.mcap"))
    assert "4 to run on 2 local worker(s)" in capsys.readouterr().out


def test_resumes_after_an_interruption(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    real = sweep_mod.run_case
    calls = []

    def interrupted(case):
        calls.append(case.id)
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C during the third case
        return real(case)

    monkeypatch.setattr(sweep_mod, "run_case", interrupted)
    args = ["simulate", "--sweep", str(_sweep_file(tmp_path)), "--out", str(out), "--workers", "1"]
    assert main(args) == 130
    assert len(_rows(out)) == 2
    first_rows = {p.name: p.read_text() for p in (out / "rows").glob("*.json")}
    calls.clear()
    monkeypatch.setattr(sweep_mod, "run_case", lambda case: (calls.append(case.id), real(case))[1])
    assert main(args) == 0
    assert "2 already done, 2 to run" in capsys.readouterr().out
    assert len(calls) == 2 and not set(calls) & {n[:-5] for n in first_rows}
    assert {p.name: p.read_text() for p in (out / "rows").glob("*.json") if p.name in first_rows} == first_rows
    assert len(_rows(out)) == 4
    # an edited case is a new case: only it runs again
    calls.clear()
    assert main(["simulate", "--sweep", str(_sweep_file(tmp_path, SWEEP.replace("[80, 120]", "[80, 125]"))),
                 "--out", str(out), "--workers", "1"]) == 0
    assert len(calls) == 2 and len(_rows(out)) == 4


def test_bad_sweep_files(tmp_path, capsys):
    bad = SWEEP.replace("vehicle.speed_kmh: [80, 120]", "vehicle.speed_kmh: [80, 900]")
    assert main(["simulate", "--sweep", str(_sweep_file(tmp_path, bad)), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "sweep case 1" in err and "vehicle.speed_kmh" in err
    assert main(["simulate", "--sweep", str(_sweep_file(tmp_path, "grid: {a: 1}\n"))]) == 2
    assert "sweep grid.a: expected a non-empty list" in capsys.readouterr().err


def test_dask_scheduler(tmp_path):
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        assert main(["simulate", "--sweep", str(_sweep_file(tmp_path)), "--out", str(out),
                     "--scheduler", address]) == 0
        with distributed.Client(address) as client:
            executed = client.run(lambda dask_worker: dask_worker.state.executed_count)
    assert len(executed) == 2 and sum(executed.values()) == 4  # the four cases ran on the cluster's workers
    rows = _rows(out)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert all((out / "recordings" / f"{r['id']}.mcap").stat().st_size > 0 for r in rows)
    assert json.loads((out / "cases.json").read_text())[0]["name"] == "round"


def test_example_sweep_file_expands(tmp_path):
    from railsim_node.commands.sweep_spec import load_sweep
    from railsim_node.instruments.config import DEFAULT_INSTRUMENTS_FILE
    sw = load_sweep(DEFAULT_INSTRUMENTS_FILE.parent / "sweeps" / "example.yaml", tmp_path)
    assert len(sw.cases) == 18 and len({c.id for c in sw.cases}) == 18
    assert sw.param_keys == ("vehicle.speed_kmh", "wheel.flats", "vehicle.car_body_mass_kg")
    assert all(c.instruments == str(DEFAULT_INSTRUMENTS_FILE) for c in sw.cases)


def test_a_broken_case_does_not_end_the_sweep(tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    real = sweep_mod.run_case

    def flaky(case):
        if case.index == 0:
            raise OSError("disk full")
        return real(case)

    monkeypatch.setattr(sweep_mod, "run_case", flaky)
    args = ["simulate", "--sweep", str(_sweep_file(tmp_path)), "--out", str(out), "--workers", "1"]
    assert main(args) == 1
    assert "error (not recorded as done): OSError: disk full" in capsys.readouterr().out
    assert len(_rows(out)) == 3
    monkeypatch.setattr(sweep_mod, "run_case", real)
    assert main(args) == 0 and len(_rows(out)) == 4
    assert "3 already done, 1 to run" in capsys.readouterr().out
