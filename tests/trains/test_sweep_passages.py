"""`railsim simulate --sweep` over train passages: each case a passage, its wheels (with their
ground truth) in wheels.parquet, its recording and truth CSV per case, resumable as any sweep."""

import pytest

from railsim_node.cli import main

SWEEP = """name: passages
set: [train.layout=train, train.wagons=1, solver.dt_s=1e-4, 'wheel.flats=[]']
instruments: default
instrument_set: [defaults.rate_hz=10000]
grid:
  vehicle.speed_kmh: [80, 100]
cases:
  - {name: loaded, train.loads: {seed: 2}}
"""


def test_a_sweep_of_passages_writes_every_wheel_and_resumes(tmp_path, capsys):
    pd = pytest.importorskip("pandas")
    f = tmp_path / "sweep.yaml"
    f.write_text(SWEEP)
    out = tmp_path / "out"
    args = ["simulate", "--sweep", str(f), "--out", str(out), "--workers", "1"]
    assert main(args) == 0
    cases = pd.read_parquet(out / "summary.parquet")
    assert cases["status"].tolist() == ["ok", "ok"] and cases["n_wheels"].tolist() == [4, 4]
    wheels = pd.read_parquet(out / "wheels.parquet")
    assert len(wheels) == 8 and sorted(wheels["wheel"].unique().tolist()) == [0, 1, 2, 3]
    assert wheels["truth_wagon"].tolist() == [0] * 8 and wheels["truth_n_flats"].tolist() == [0] * 8
    assert wheels["detector_complete"].all() and (wheels["detector_bridges_measured"] > 0).all()
    assert wheels.groupby("id")["truth_payload_kg"].nunique().tolist() == [1, 1]
    for rec in cases["recording"]:
        assert (out / "recordings" / rec.split("/")[-1]).exists()
    recordings = sorted(p.name for p in (out / "recordings").iterdir())
    assert len(recordings) == 4 and sum(n.endswith(".truth.csv") for n in recordings) == 2
    assert not [n for n in recordings if "partial" in n]
    capsys.readouterr()
    assert main(args) == 0
    assert "2 already done, 0 to run" in capsys.readouterr().out
