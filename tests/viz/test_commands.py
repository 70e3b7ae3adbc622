"""railsim view / snapshot / report on a short run recorded to MCAP."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from viz_helpers import independent_messages, mimalloc_purge_delays, picture, rrd_column, snapshot, verify

from railsim_node.cli import main
from railsim_node.viz import scene
from railsim_node.viz.recording_data import load_recording
from railsim_node.viz.report import make_report
from railsim_node.viz.rrd import rrd_entity_rows


@pytest.fixture(scope="module")
def viewed(short_files, tmp_path_factory):
    rrd = tmp_path_factory.mktemp("view") / "from_mcap.rrd"
    assert main(["view", str(short_files[1]), "-o", str(rrd)]) == 0
    return rrd


def test_view_builds_the_same_scene(short_files, viewed):
    live_rrd, mcap, block, _ = short_files
    verify(viewed)
    stamps, clouds = independent_messages(mcap, "/railsim/track/rail_profile")
    rows = rrd_entity_rows(viewed)
    assert rows["/world/rail"] == len(clouds) == len(block.fields)
    assert rows["/world/wheel_0"] == len(clouds)
    assert rows["/plots/contact_force/wheel_0"] == len(block)
    # The rail strips from the recording and from the live run are the same points.
    t_rec, rail_rec = rrd_column(viewed, "/world/rail", "LineStrips3D:strips")
    t_live, rail_live = rrd_column(live_rrd, "/world/rail", "LineStrips3D:strips")
    np.testing.assert_allclose(t_rec, t_live, atol=1e-9)
    np.testing.assert_allclose(t_rec, stamps, atol=1e-9)
    for i in (0, int(np.argmax(block.fields.contact_normal_force_n[:, 0])), len(t_rec) - 1):
        np.testing.assert_allclose(np.asarray(rail_rec[i][0]), np.asarray(rail_live[i][0]), atol=2e-6)
    # The wheel turns the same way.
    _, q_rec = rrd_column(viewed, "/world/wheel_0", "Transform3D:quaternion")
    _, q_live = rrd_column(live_rrd, "/world/wheel_0", "Transform3D:quaternion")
    np.testing.assert_allclose(np.asarray(q_rec)[:, 0], np.asarray(q_live)[:, 0], atol=1e-5)
    # Sleepers, soil masses, contact point and force arrow: the recording carries them all.
    for entity, component in [("/world/sleepers", "Boxes3D:centers"), ("/world/soil/layer_1", "Boxes3D:centers"),
                              ("/world/soil/layer_3", "Boxes3D:centers"), ("/world/contact_0", "Points3D:positions"),
                              ("/world/force_0", "Arrows3D:vectors"), ("/world/bogie_0", "Boxes3D:centers")]:
        _, rec = rrd_column(viewed, entity, component)
        _, live = rrd_column(live_rrd, entity, component)
        assert len(rec) == len(live) == len(block.fields), entity
        for i in (0, len(rec) // 2, len(rec) - 1):
            np.testing.assert_allclose(np.asarray(rec[i]), np.asarray(live[i]), atol=2e-6, err_msg=entity)


def test_recording_data_matches_the_run(short_files):
    _, mcap, block, sim = short_files
    data = load_recording(mcap)
    assert data.observed_sleepers == list(sim.observed_sleepers)
    np.testing.assert_allclose(data.series.time_s, block.time_s, atol=1e-9)
    np.testing.assert_allclose(data.series.contact_normal_force_n, block.contact_normal_force_n, rtol=1e-9)
    np.testing.assert_allclose(data.series.soil_acceleration_m_s2, block.soil_acceleration_m_s2, rtol=1e-9,
                               atol=1e-9)
    np.testing.assert_allclose(data.frames.rail_deflection_m, block.fields.rail_deflection_m, atol=1e-12)
    np.testing.assert_allclose(data.frames.wheel_angle_rad, block.fields.wheel_angle_rad, atol=1e-9)


def test_report_pngs_plot_the_files_data(short_files, tmp_path):
    _, mcap, block, sim = short_files
    out = tmp_path / "report"
    assert main(["report", str(mcap), "-o", str(out)]) == 0
    names = ["rail.png", "penetration.png", "contact_force.png", "accelerations.png"]
    for n in names:
        p = out / n
        assert p.is_file() and p.stat().st_size > 10_000, n
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The plotted lines are the file's data (decoded independently), in the labelled units.
    data = load_recording(mcap, with_frames=False)
    report = make_report(data.series, tmp_path / "again", observed_sleepers=data.observed_sleepers)
    t, wrench = independent_messages(mcap, "/railsim/wheel_0/contact_force")
    force = report.line("contact_force", "contact normal force")
    np.testing.assert_allclose(force.x, t, atol=1e-9)
    np.testing.assert_allclose(force.y, [m.wrench.force.z / 1e3 for m in wrench], rtol=1e-12)
    t, rail = independent_messages(mcap, "/railsim/wheel_0/rail")
    defl = report.line("rail", "rail deflection under the wheel")
    np.testing.assert_allclose(defl.y, [-m.vector.x * 1e3 for m in rail], rtol=1e-12)  # z up -> down +
    vel, acc = report.line("rail", "rail velocity"), report.line("rail", "rail acceleration")
    np.testing.assert_allclose(vel.y, [-m.vector.y for m in rail], rtol=1e-12)
    np.testing.assert_allclose(acc.y, [-m.vector.z for m in rail], rtol=1e-12)
    t, pen = independent_messages(mcap, "/railsim/wheel_0/penetration")
    np.testing.assert_allclose(report.line("penetration", "penetration (negative: gap)").y,
                               [m.vector.x * 1e3 for m in pen], rtol=1e-12)
    t, imu = independent_messages(mcap, f"/railsim/sleeper_{sim.observed_sleepers[0]}/imu")
    np.testing.assert_allclose(report.line("accelerations", "sleeper acceleration").y,
                               [-m.linear_acceleration.z for m in imu], rtol=1e-12)
    n = sim.observed_sleepers[0]
    t, imu = independent_messages(mcap, f"/railsim/sleeper_{n}/soil_2/imu")
    soil = report.line("accelerations", "soil acceleration", f"sleeper {n} soil layer 2")
    np.testing.assert_allclose(soil.y, [-m.linear_acceleration.z for m in imu], rtol=1e-12)
    assert report.impact_s == pytest.approx(0.0854, abs=2e-3)


def test_snapshot_shows_the_scene(short_files, tmp_path, capsys):
    out = tmp_path / "snap"
    snapshot([str(short_files[0]), "--at", "0.05", "--at", "0.0855", "-o", str(out)], capsys)
    pngs = sorted(out.glob("*.png"))
    assert [p.name for p in pngs] == ["scene_t0.050000s.png", "scene_t0.085500s.png"]
    a, b = (picture(p) for p in pngs)
    assert a.shape[0] > 300 and a.shape[1] > 500
    # Not blank: the background is near-black; a good part of the picture is the scene.
    lit = (a.max(axis=2) > 0.2).mean()
    assert lit > 0.1, lit
    assert a.std() > 0.05
    # The wheel outline (red) and the sleepers (grey) are drawn.
    red = (a[..., 0] > 0.5) & (a[..., 1] < 0.3) & (a[..., 2] < 0.3)
    assert red.sum() > 200
    # The scene moves between the two times (wheel travelled ~1 m, the flat came round).
    assert np.abs(a - b).mean() > 0.005


def test_snapshot_rejects_times_outside_the_run(short_files, tmp_path, capsys):
    assert main(["snapshot", str(short_files[0]), "--at", "5", "-o", str(tmp_path)]) == 2
    assert "outside" in capsys.readouterr().err


def test_snapshot_of_a_recording(short_files, tmp_path, capsys):
    """An .mcap goes through the same scene (built in a temporary .rrd) into the picture."""
    out = tmp_path / "snap"
    snapshot([str(short_files[1]), "--at", "0.0835", "--whole-window", "-o", str(out)], capsys)
    a = picture(out / "scene_t0.083500s.png")
    assert (a.max(axis=2) > 0.2).mean() > 0.1 and a.std() > 0.05


def test_view_draws_the_vehicle_like_the_live_run(short_scenario, run_sim, tmp_path):
    """Without a contact mass (the wheelset carries the rim) and with two wheels, the scene from
    the recording hangs the wheels, bogie and car body where the live run does."""
    from railsim_node.sinks import McapSink
    from railsim_node.sim import Simulation, load_scenario
    from railsim_node.viz.rerun_sink import RerunSink

    sc = load_scenario(None, ["solver.dt_s=1e-5", "solver.duration_s=0.01", "vehicle.contact_mass_kg=0",
                              "train.layout=bogie"])
    sim = Simulation(sc)
    live, mcap, viewed = tmp_path / "live.rrd", tmp_path / "run.mcap", tmp_path / "viewed.rrd"
    run_sim(sim, [RerunSink(live, sim), McapSink(mcap, sim)])
    assert main(["view", str(mcap), "-o", str(viewed)]) == 0
    verify(viewed)
    for entity, component in [("/world/wheel_0", "Transform3D:translation"),
                              ("/world/wheel_1", "Transform3D:translation"),
                              ("/world/bogie_0", "Boxes3D:centers"), ("/world/car_body_0", "Boxes3D:centers")]:
        t_live, a = rrd_column(live, entity, component)
        t_rec, b = rrd_column(viewed, entity, component)
        np.testing.assert_allclose(t_rec, t_live, atol=1e-9)
        a, b = np.array([v[0] for v in a]), np.array([v[0] for v in b])
        if "car_body" not in entity:  # the body hardly moves in 10 ms; the rest must (or this means nothing)
            assert np.ptp(a[:, 2]) > 1e-5, entity
        np.testing.assert_allclose(b, a, atol=2e-6, err_msg=entity)


def test_simulate_writes_the_scene(tmp_path, capsys):
    """`railsim simulate --rrd`: 20 ms at 2 kHz snapshots and 10 kHz samples; --scale and
    --frame-every apply."""
    run = ["simulate", "--set", "solver.dt_s=1e-5", "--set", "solver.duration_s=0.02", "--rrd"]
    rrd, thin = tmp_path / "sim.rrd", tmp_path / "thin.rrd"
    assert main([*run, str(rrd)]) == 0
    assert main([*run, str(thin), "--scale", "20", "--frame-every", "2"]) == 0
    for path in (rrd, thin):
        verify(path)
    rows = rrd_entity_rows(rrd)
    assert rows["/world/rail"] == rows["/world/wheel_0"] == 40
    assert rows["/plots/contact_force/wheel_0"] == 200
    assert rrd_entity_rows(thin)["/world/rail"] == 20
    _, a = rrd_column(rrd, "/world/rail", "LineStrips3D:strips")
    _, b = rrd_column(thin, "/world/rail", "LineStrips3D:strips")
    za, zb = np.asarray(a[-2][0])[:, 2], np.asarray(b[-1][0])[:, 2]
    assert np.abs(za).max() > 0.01
    np.testing.assert_allclose(zb, za * 20 / scene.SceneSettings().scale, atol=1e-6)


def test_rerun_gives_freed_memory_back_in_simulate(tmp_path):
    """The `railsim` console script sets MIMALLOC_PURGE_DELAY=0 before rerun loads, as the node
    does (viz/allocator.py; tests/viz/test_node_rerun.py): every mimalloc prints the value it uses."""
    env = {k: v for k, v in os.environ.items() if k != "MIMALLOC_PURGE_DELAY"}
    r = subprocess.run([str(Path(sys.executable).with_name("railsim")), "simulate", "--set", "solver.duration_s=0.005",
                        "--rrd", str(tmp_path / "sim.rrd")], env={**env, "MIMALLOC_VERBOSE": "1"},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    delays = mimalloc_purge_delays(r.stderr)
    assert delays and set(delays) == {"0"}, r.stderr


@pytest.mark.parametrize("argv", [["view", "{mcap}", "-o", "/proc/railsim/x.rrd"],
                                  ["report", "{mcap}", "-o", "/proc/railsim"],
                                  ["view", "{rrd}", "-o", "{tmp}/x.rrd"],
                                  ["view", "{mcap}", "-o", "{tmp}/x.rrd", "--scale", "-1"]])
def test_bad_paths_and_values_are_one_line(short_files, tmp_path, capsys, argv):
    rrd, mcap = short_files[0], short_files[1]
    argv = [a.format(mcap=mcap, rrd=rrd, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"railsim {argv[0]}: error: "), err


def test_calm_frames_are_thinned_impacts_kept(short_files, tmp_path):
    """--calm-every 10: 2 kHz around the impact, 200 Hz elsewhere."""
    _, mcap, block, _ = short_files
    rrd = tmp_path / "calm.rrd"
    assert main(["view", str(mcap), "-o", str(rrd), "--calm-every", "10"]) == 0
    verify(rrd)
    t, _ = rrd_column(rrd, "/world/rail", "LineStrips3D:strips")
    f = block.fields
    margin = scene.SceneSettings().impact_margin_s
    static = scene.SceneGeometry.from_simulation(short_files[3]).static_wheel_load_n[0]
    hit = f.time_s[np.abs(f.contact_normal_force_n[:, 0] - static) > 0.1 * static]
    assert hit.size > 0
    near = f.time_s[(f.time_s >= hit[0] - margin - 1e-9) & (f.time_s <= hit[-1] + margin + 1e-9)]
    assert np.isin(np.round(near, 6), np.round(t, 6)).all()  # every frame around the impact
    calm = t[t < hit[0] - margin - 1e-9]
    np.testing.assert_allclose(np.diff(calm), 10 / 2000.0, atol=1e-9)  # one in ten before it
    assert len(t) < len(f) / 2
