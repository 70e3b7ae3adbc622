"""`railsim report`, `view` and `snapshot` of a recording with wayside instruments: a 3-wagon train
(12 wheels; wheel 0 with the default 100 mm flat, wheel 6 with a 60 mm one) recorded by
`railsim simulate --instruments` without track snapshots, so that its view is the passage's."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest
from viz_helpers import picture, rrd_column, snapshot, verify

from railsim_node.cli import main
from railsim_node.viz.envelope import Envelope
from railsim_node.viz.passage_data import load_passage, truth_from_csv, truth_from_scenario
from railsim_node.viz.passage_report import COLOR_FLAT, axle_rows, make_passage_report, wagon_boundaries
from railsim_node.viz.passage_scene import PassageSceneSettings, rrd_from_passage, stretch_m, wheel_frames_s
from railsim_node.viz.rrd import rrd_entity_rows

FLAT_WHEELS = {0: (0.1,), 6: (0.06,)}
ALARMS_N = (150e3, 200e3)  # low enough that a round wheel's dynamic load in this run reaches one
# --coupled: the one-window train, whose recording has the per-wheel topics the paper figures need and
# no ground-truth table (the truth then comes from the scenario); a passage of its own is tested below.
PASSAGE = ["--coupled", "--set", "train.layout=train", "--set", "train.wagons=3", "--set", "vehicle.speed_kmh=150",
           "--set", "solver.dt_s=2e-5", "--set", "solver.duration_s=1.02", "--set", "output.field_rate_hz=0",
           "--set", "output.rate_hz=2000",
           "--set", "train.wheels=[{index: 6, flats: [{length_m: 0.06, angle_deg: 40}]}]",
           "--instruments", "msgs_config/instruments.yaml", "--instrument-set", "defaults.rate_hz=25000",
           "--instrument-set", f"detector.alarm_levels_n=[{ALARMS_N[0]}, {ALARMS_N[1]}]"]
# The passage as the view's size is judged: issue 13's 60 wagons (240 wheels) at 100 km/h.
LONG_WHEELS, LONG_SPEED_M_S, LONG_TRAIN_M = 240, 100 / 3.6, 60 * 13.92
RRD_LIMIT_BYTES = 200e6


@pytest.fixture(scope="module")
def passage_mcap(tmp_path_factory) -> Path:
    root = Path(__file__).resolve().parents[2]
    path = tmp_path_factory.mktemp("passage") / "train3.mcap"
    import os
    cwd = os.getcwd()
    os.chdir(root)  # the instruments file is given relative to the repository
    try:
        assert main(["simulate", *PASSAGE, "--mcap", str(path), "--progress", "off"]) == 0
    finally:
        os.chdir(cwd)
    return path


@pytest.fixture(scope="module")
def passage(passage_mcap):
    return load_passage(passage_mcap, n_bins=2000)


def independent(mcap: Path, topic: str):
    from mcap_ros2.reader import read_ros2_messages

    return [m.ros_msg for m in read_ros2_messages(str(mcap), topics=[topic])]


def test_report_draws_the_paper_figures_and_the_passage(passage_mcap, tmp_path):
    out = tmp_path / "report"
    assert main(["report", str(passage_mcap), "-o", str(out)]) == 0
    for name in ("rail", "penetration", "contact_force", "accelerations", "train_report", "instrument_signals"):
        p = out / f"{name}.png"
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 20_000, name
    train, signals = picture(out / "train_report.png"), picture(out / "instrument_signals.png")
    for img in (train, signals):
        assert img.shape[0] > 400 and img.shape[1] > 800 and img.std() > 0.05
    red = (train[..., 0] > 0.75) & (train[..., 1] < 0.25) & (train[..., 2] < 0.25)
    assert red.sum() > 2000  # the two flat wheels' bars


def test_the_train_report_marks_the_truths_flats_and_the_detectors_loads(passage_mcap, passage, tmp_path):
    rows = axle_rows(passage)
    assert [r.wheel for r in rows] == list(range(12)) and [r.wagon for r in rows] == [w // 4 for w in range(12)]
    assert {r.wheel: r.flat_lengths_m for r in rows if r.has_flat} == FLAT_WHEELS
    assert {r.wheel for r in rows if r.color == COLOR_FLAT} == set(FLAT_WHEELS)
    assert rows[6].flat_label == "60 mm"
    assert wagon_boundaries(rows) == [3.5, 7.5]
    # Every wheel's peak and alarm are the detector topic's, decoded by another reader.
    statuses = {}
    for msg in independent(passage_mcap, "/railsim/instruments/detector"):
        for s in msg.status:
            v = {kv.key: kv.value for kv in s.values}
            statuses[int(v["wheel"])] = (float(v["peak_load_n"]), int(v["alarm_index"]))
    assert sorted(statuses) == list(range(12))
    for r in rows:
        assert r.peak_load_n == statuses[r.wheel][0] and r.alarm_index == statuses[r.wheel][1]
    alarms = [r for r in rows if r.alarm_index]
    assert alarms and all(r.peak_load_n >= ALARMS_N[0] for r in alarms)
    assert passage.alarm_levels_n == ALARMS_N
    report = make_passage_report(passage, tmp_path)
    assert [p.name for p in report.paths] == ["train_report.png", "instrument_signals.png"]


def test_signals_are_read_whole_and_their_peaks_kept(passage_mcap, passage, tmp_path):
    msgs = independent(passage_mcap, "/railsim/instruments/crib_4/load")
    load = np.array([m.wrench.force.z for m in msgs])
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs])
    env = passage.signals["crib_4"]
    assert env.samples == load.size
    t, v = env.points()
    assert t.size <= 2 * env.n_bins < load.size  # thinned ...
    assert v.max() == load.max() and v.min() == load.min()  # ... but every extreme kept, at its time
    assert t[np.argmax(v)] == pytest.approx(stamps[np.argmax(load)], abs=1e-9)
    assert np.all(np.isin(v, load))  # only real samples
    report = make_passage_report(passage, tmp_path)
    t_line, kn = report.signal_lines["crib_4"]
    np.testing.assert_allclose(kn, v / 1e3)


def test_envelope_of_blocks_in_any_order_is_the_whole_signals():
    rng = np.random.default_rng(3)
    t = np.arange(200_000) / 50_000.0
    v = rng.normal(size=t.size)
    spikes = rng.choice(t.size, 25, replace=False)
    v[spikes] = 50 + rng.random(25)
    whole = Envelope.spanning(t[0], t[-1], n_bins=500)
    whole.add(t, v)
    parts = Envelope.spanning(t[0], t[-1], n_bins=500)
    blocks = np.array_split(np.arange(t.size), 37)
    for k in rng.permutation(len(blocks)):
        parts.add(t[blocks[k]], v[blocks[k]])
    np.testing.assert_array_equal(whole.points()[1], parts.points()[1])
    tp, vp = whole.points()
    assert tp.size <= 1000 and np.all(np.diff(tp) >= 0)
    for i in spikes:  # no two spikes share a bin here, so each is its bin's max
        assert np.any((tp == t[i]) & (vp == v[i]))


def test_truth_from_the_files_csv_equals_the_scenarios(passage):
    truth = truth_from_scenario(passage.scenario)
    assert passage.truth_source == "scenario" and passage.truth == truth
    out = io.StringIO()
    w = csv.writer(out)
    w.writerow(["wheel", "wagon", "axle_in_wagon", "offset_m", "static_load_n", "n_flats", "flat1_length_m",
                "flat1_depth_m", "t_crib_1_s"])
    for t in truth:
        w.writerow([t.wheel, t.wagon, t.wheel % 4, repr(t.offset_m), repr(t.static_load_n), len(t.flat_lengths_m),
                    repr(t.flat_lengths_m[0]) if t.flat_lengths_m else "", "", 0.1])
    assert truth_from_csv(out.getvalue()) == truth
    with pytest.raises(ValueError, match="ground-truth"):
        truth_from_csv("a,b\n1,2\n")


def test_view_draws_each_wheel_only_on_the_sites_stretch(passage_mcap, passage, tmp_path):
    rrd = tmp_path / "passage.rrd"
    assert main(["view", str(passage_mcap), "-o", str(rrd)]) == 0
    verify(rrd)
    s = PassageSceneSettings()
    lo, hi = stretch_m(passage, s)
    rows = rrd_entity_rows(rrd)
    for w in range(12):
        t_expected = wheel_frames_s(passage, w, s)
        assert t_expected.size > 0 and rows[f"/world/wheels/wheel_{w}"] >= t_expected.size
        t, xyz = rrd_column(rrd, f"/world/wheels/wheel_{w}", "Transform3D:translation")
        np.testing.assert_allclose(t, t_expected, atol=1e-9)
        x = np.array([p[0] for p in xyz]).reshape(-1, 3)[:, 0]  # float32 in the file
        assert x.min() >= lo - 1e-5 and x.max() <= hi + 1e-5
        np.testing.assert_allclose(x, passage.wheel_x_m(w, t), atol=1e-5)
        assert t[-1] - t[0] < (hi - lo) / passage.speed_m_s + 1e-9  # not the wheel's whole run
    # The wheels drawn where the signals say they are: at its detector peak each wheel lies between
    # the gauges of the bridge that measured it (less the filter's delay: millimetres).
    gauges = {i.name: i.gauge_x_m for i in passage.instruments if i.gauge_x_m}
    for w, det in passage.detector.items():
        x = float(passage.wheel_x_m(w, det.peak_time_s))
        assert gauges[det.peak_bridge][0] < x < gauges[det.peak_bridge][1] + 0.01, (w, x, det.peak_bridge)
    for name in ("crib_4", "pad_5", "rail_foot_4"):
        kind = next(i.kind for i in passage.instruments if i.name == name)
        assert rows[f"/plots/{kind}/{name}"] > 100
    assert rows["/plots/detector/flat_wheels"] == 2
    assert rows["/log/detector"] == 12


def test_rrd_size_of_a_60_wagon_passage_is_extrapolated_under_the_limit(passage, tmp_path):
    """Bytes per wheel (a fixed part and a part per frame, from two frame rates) and per signal
    sample, measured here, scaled to 240 wheels at 100 km/h over a 60-wagon passage."""
    size = {}
    scenes = {}
    for key, rate, wheels, signals in [("site", 500.0, False, False), ("wheels", 500.0, True, False),
                                       ("wheels2", 1000.0, True, False), ("signals", 500.0, False, True)]:
        path = tmp_path / f"{key}.rrd"
        scenes[key] = rrd_from_passage(passage, path, PassageSceneSettings(frame_rate_hz=rate), wheels=wheels,
                                       signals=signals)
        size[key] = path.stat().st_size
    n = len(passage.truth)
    rows1, rows2 = scenes["wheels"].wheel_rows, scenes["wheels2"].wheel_rows
    assert rows2 > 1.8 * rows1
    per_row = (size["wheels2"] - size["wheels"]) / (rows2 - rows1)
    per_wheel = (size["wheels"] - size["site"] - per_row * rows1) / n
    per_sample = (size["signals"] - size["site"]) / scenes["signals"].signal_samples
    assert per_row > 0 and per_sample > 0
    s = PassageSceneSettings()
    lo, hi = stretch_m(passage, s)
    rows_per_wheel = (hi - lo) / LONG_SPEED_M_S * s.frame_rate_hz + 1
    duration_s = (LONG_TRAIN_M + hi - lo) / LONG_SPEED_M_S
    samples = 2 * duration_s / s.signal_bin_s * len(passage.instruments)
    estimate = size["site"] + LONG_WHEELS * (max(per_wheel, 0.0) + per_row * rows_per_wheel) + per_sample * samples
    print(f"rrd estimate for 240 wheels: {estimate / 1e6:.1f} MB ({per_wheel:.0f} B per wheel + {per_row:.1f} B per "
          f"frame, {per_sample:.2f} B per signal sample, {samples:.0f} samples)")
    assert estimate < RRD_LIMIT_BYTES


def test_snapshot_of_a_passage(passage_mcap, passage, tmp_path, capsys):
    """At the time wheel 6 (the 60 mm flat) is over the site's middle, it is drawn, red."""
    lo, hi = passage.site_extent_m()
    at = (0.5 * (lo + hi) - passage.scenario.vehicle.start_position_m - passage.truth[6].offset_m) / passage.speed_m_s
    out = tmp_path / "snap"
    snapshot([str(passage_mcap), "--at", f"{at:.4f}", "-o", str(out)], capsys)
    img = picture(next(out.glob("*.png")))
    assert (img.max(axis=2) > 0.2).mean() > 0.05 and img.std() > 0.05
    red = (img[..., 0] > 0.5) & (img[..., 1] < 0.3) & (img[..., 2] < 0.3)
    assert red.sum() > 200


@pytest.mark.parametrize("argv, words", [
    (["report", "{text}", "-o", "{tmp}/r"], "not an MCAP"),
    (["view", "{tmp}/missing.mcap", "-o", "{tmp}/x.rrd"], "no such file"),
    (["snapshot", "{mcap}", "--at", "99", "-o", "{tmp}/s"], "outside"),
])
def test_bad_input_is_one_line(passage_mcap, tmp_path, capsys, argv, words):
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    argv = [a.format(mcap=passage_mcap, text=text, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"railsim {argv[0]}: error: ") and words in err[0], err


def test_the_plain_reader_gives_what_the_index_gives(passage_mcap):
    """A file read without its chunk index (mcap's reader in order) decodes to the same columns."""
    import copy

    from railsim_node.viz.mcap_columns import Column, iter_columns
    from railsim_node.viz.recording_data import open_mcap

    cols = [Column("/railsim/instruments/crib_2/strain", ("vector.x", "vector.y", "vector.z")),
            Column("/railsim/instruments/sleeper_4_acc/imu", ("linear_acceleration.z",))]
    got = {}
    with passage_mcap.open("rb") as fh:
        reader, summary = open_mcap(fh, passage_mcap)
        plain = copy.copy(summary)
        plain.chunk_indexes = []
        for key, summ in (("index", summary), ("plain", plain)):
            blocks = {}
            for topic, st, v in iter_columns(fh, reader, summ, cols):
                blocks.setdefault(topic, []).append((st, v))
            got[key] = {t: (np.concatenate([b[0] for b in bl]), np.concatenate([b[1] for b in bl]))
                        for t, bl in blocks.items()}
    for topic in got["index"]:
        np.testing.assert_array_equal(got["index"][topic][0], got["plain"][topic][0])
        np.testing.assert_array_equal(got["index"][topic][1], got["plain"][topic][1])
    # Messages of another length than the channel's first are decoded one by one: the same values.
    from railsim_node.viz.mcap_columns import _ChannelDecoder

    with passage_mcap.open("rb") as fh:
        reader, summary = open_mcap(fh, passage_mcap)
        raw = [m.data for _, _, m in reader.iter_messages(topics=[cols[0].topic])][:50]
    decoder = _ChannelDecoder("geometry_msgs/msg/Vector3Stamped", cols[0].fields, raw[0])
    rows = np.frombuffer(b"".join(raw), np.uint8).reshape(len(raw), -1)
    for a, b in zip(decoder.each(raw), decoder.rows(rows)):
        np.testing.assert_array_equal(a, b)
    msgs = independent(passage_mcap, "/railsim/instruments/crib_2/strain")
    np.testing.assert_array_equal(got["index"]["/railsim/instruments/crib_2/strain"][1][:, 1],
                                  [m.vector.y for m in msgs])
    assert np.isfinite(got["index"]["/railsim/instruments/sleeper_4_acc/imu"][1]).all()


def test_report_and_view_of_a_decomposed_passage_read_its_ground_truth(tmp_path):
    """`railsim simulate` of a train writes its passage (no per-wheel topics, the ground truth in the
    file): report and view read it, the truth from the file's table."""
    root = Path(__file__).resolve().parents[2]
    mcap = tmp_path / "p.mcap"
    args = ["--set", "train.layout=train", "--set", "train.wagons=1", "--set", "vehicle.speed_kmh=150",
            "--set", "solver.dt_s=2e-5", "--set", "wheel.flats=[]",
            "--instruments", str(root / "msgs_config" / "instruments.yaml"),
            "--instrument-set", "defaults.rate_hz=25000"]
    assert main(["simulate", *args, "--mcap", str(mcap), "--progress", "off"]) == 0
    data = load_passage(mcap, n_bins=500)
    assert data.truth_source == "ground_truth" and [t.wheel for t in data.truth] == [0, 1, 2, 3]
    assert main(["report", str(mcap), "-o", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "train_report.png").stat().st_size > 20_000
    assert main(["view", str(mcap), "-o", str(tmp_path / "p.rrd")]) == 0
    verify(tmp_path / "p.rrd")
