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


def _sweep_args(tmp_path, text: str) -> tuple[list[str], object]:
    """The command line of a local sweep of `text` (one worker) and its output folder."""
    f = tmp_path / "sweep.yaml"
    f.write_text(text)
    out = tmp_path / "out"
    return ["simulate", "--sweep", str(f), "--out", str(out), "--workers", "1"], out


def test_a_sweep_of_passages_writes_every_wheel_and_resumes(tmp_path, capsys):
    pd = pytest.importorskip("pandas")
    args, out = _sweep_args(tmp_path, SWEEP)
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


# Flats drawn per case: a base draw in `set`, each case's seed (and one a nested distribution key
# and a track condition) as dotted keys into it; the round case draws at share 0.
FLATS_SWEEP = """name: flats
set: [train.layout=train, train.wagons=1, solver.dt_s=1e-4, 'wheel.flats=[]',
      'train.wheel_flats={share_flat: 0.5, length_m: {distribution: uniform, low: 0.04, high: 0.08}}']
instruments: default
instrument_set: [defaults.rate_hz=10000]
cases:
  - {name: round, train.wheel_flats.share_flat: 0, train.wheel_flats.seed: 1}
  - {name: flats, train.wheel_flats.seed: 1}
  - {name: flats_soft_pads, train.wheel_flats.seed: 1, track.pad.stiffness_n_m: 7e7}
  - {name: other_seed, train.wheel_flats.seed: 2, train.wheel_flats.length_m.low: 0.06}
"""
DRAWN = ["wheel", "truth_n_flats", "truth_flat1_length_m", "truth_flat1_shape", "truth_flat1_angle_deg"]


def _drawn(wheels, name):
    return wheels[wheels["name"] == name][DRAWN].reset_index(drop=True)


def test_a_sweep_varies_the_flat_draw_its_seed_and_the_track_and_labels_every_wheel(tmp_path, capsys):
    pd = pytest.importorskip("pandas")
    args, out = _sweep_args(tmp_path, FLATS_SWEEP)
    assert main(args) == 0
    cases = pd.read_parquet(out / "summary.parquet").set_index("name")
    assert cases["status"].tolist() == ["ok"] * 4
    assert cases["train.wheel_flats.seed"].tolist() == [1, 1, 1, 2]  # a swept key: its own int column
    truth = {name: (out / "recordings" / f"{cases.loc[name, 'id']}.truth.csv").read_text() for name in cases.index}
    wheels = pd.read_parquet(out / "wheels.parquet")
    flat_wheels = wheels[(wheels["name"] == "flats") & (wheels["truth_n_flats"] > 0)]
    assert (wheels[wheels["name"] == "round"]["truth_n_flats"] == 0).all()
    assert len(flat_wheels) == 2  # round(0.5 x 4 wheels)
    assert flat_wheels["truth_flat1_length_m"].between(0.04, 0.08).all()
    other = wheels[(wheels["name"] == "other_seed") & (wheels["truth_n_flats"] > 0)]
    assert len(other) == 2 and other["truth_flat1_length_m"].between(0.06, 0.08).all()  # its nested key
    # the same seed draws the same flats, also on another track; another seed others
    assert _drawn(wheels, "flats").equals(_drawn(wheels, "flats_soft_pads"))  # NaN (no flat) equal to NaN
    assert not _drawn(wheels, "flats").equals(_drawn(wheels, "other_seed"))
    assert truth["flats"] == truth["flats_soft_pads"]
    assert len({truth["round"], truth["flats"], truth["other_seed"]}) == 3
    # each flat wheel hits the detector harder than the same wheel round; the softer pads change the loads
    peak = wheels.set_index(["name", "wheel"])["detector_peak_load_n"]
    for w in flat_wheels["wheel"]:
        assert peak["flats", w] > 1.05 * peak["round", w], (w, peak["flats", w], peak["round", w])
    assert (peak["flats"] - peak["flats_soft_pads"]).abs().max() > 100.0
    capsys.readouterr()
    assert main(args) == 0
    assert "4 already done, 0 to run" in capsys.readouterr().out


def test_a_dotted_case_key_turns_a_null_draw_on_with_its_defaults(tmp_path):
    from railsim_node.commands.sweep_spec import load_sweep
    from railsim_node.sim import load_scenario
    f = tmp_path / "sweep.yaml"
    f.write_text("set: [train.layout=train]\ncases:\n  - {train.loads.seed: 3, train.wheel_flats.length_m.median: 0.08}\n")
    case = load_sweep(f, tmp_path / "out").cases[0]
    train = load_scenario(case.scenario, case.overrides).train
    assert train.loads.seed == 3 and train.loads.payload_kg.high == 60000.0  # the draw's own defaults
    assert train.wheel_flats.seed == 0 and train.wheel_flats.length_m.distribution == "lognormal"
    assert train.wheel_flats.length_m.median == 0.08


@pytest.mark.parametrize("case, named", [
    ("{train.wheel_flats.share_flat: 1.5}", "train.wheel_flats.share_flat: 1.5 is outside the allowed range [0, 1]"),
    ("{train.wheel_flats.length_m.high: 0.9}", "train.wheel_flats.length_m.high: 0.9 is outside the allowed range"),
    ("{track.gap_sleepers: [{sleeper: 3}]}", "track.gap_sleepers: "),  # what only a passage refuses
])
def test_a_bad_case_stops_the_sweep_at_load(tmp_path, capsys, case, named):
    args, out = _sweep_args(tmp_path, FLATS_SWEEP.replace("  - {name: round, ", f"  - {case}\n  - {{name: round, ", 1))
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("railsim simulate: error: sweep case 0 (") and named in err, err
    assert not out.exists()


def test_the_labelled_passages_example_expands_into_seeded_draws(tmp_path):
    from railsim_node.commands.sweep_spec import load_sweep
    from railsim_node.instruments.config import DEFAULT_INSTRUMENTS_FILE
    from railsim_node.sim import load_scenario
    sw = load_sweep(DEFAULT_INSTRUMENTS_FILE.parent / "sweeps" / "labelled_passages.yaml", tmp_path)
    assert len(sw.cases) == 60 and len({c.id for c in sw.cases}) == 60
    assert sw.param_keys == ("train.loads.seed", "train.wheel_flats.seed", "vehicle.speed_kmh",
                             "train.wheel_flats.length_m.median", "track.pad.stiffness_n_m")
    last = sw.cases[-1]
    sc = load_scenario(last.scenario, last.overrides)
    assert last.name == "soft_pads" and sc.track.pad.stiffness_n_m == 7e7 and sc.train.loads.seed == 2
    draw = sc.train.wheel_flats
    assert (draw.seed, draw.share_flat, draw.share_rounded) == (5, 0.05, 0.3)
    assert (draw.length_m.distribution, draw.length_m.median, draw.length_m.high) == ("lognormal", 0.06, 0.15)
