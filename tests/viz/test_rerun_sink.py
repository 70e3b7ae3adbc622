"""The .rrd that `railsim simulate --rrd` writes: valid, the expected entities, one row per frame."""

from __future__ import annotations

import numpy as np
import pytest
from viz_helpers import listening_hosts, rrd_column, verify

from railsim_node.sim import Simulation
from railsim_node.viz import scene
from railsim_node.viz.rerun_sink import RerunSink, parse_bind, parse_modes
from railsim_node.viz.rrd import rrd_entity_rows, rrd_time_range
from railsim_node.viz.viewer import Viewer, free_port

FRAME_ENTITIES = ["/world/rail", "/world/sleepers", "/world/soil/layer_1", "/world/soil/layer_2",
                  "/world/soil/layer_3", "/world/wheel_0", "/world/contact_0", "/world/force_0",
                  "/world/bogie_0", "/world/car_body_0", "/world/suspension_0"]
STATIC_ENTITIES = ["/world", "/world/wheel_0/outline", "/world/wheel_0/spokes"]


def test_rrd_verifies(short_run):
    verify(short_run[0])


def test_entities_and_frame_counts(short_run):
    path, block, sim = short_run
    rows = rrd_entity_rows(path)
    n_frames = len(block.fields)
    # 2 kHz snapshots over 0.1 s
    assert sim.field_rate_hz == pytest.approx(2000.0)
    assert n_frames == pytest.approx(0.1 * sim.field_rate_hz, abs=1)
    for e in FRAME_ENTITIES:
        assert rows.get(e) == n_frames, e
    for e in STATIC_ENTITIES:
        assert e in rows, e
    n = sim.observed_sleepers[0]
    for e in ["/plots/contact_force/wheel_0", "/plots/penetration/wheel_0", "/plots/rail_deflection/wheel_0",
              f"/plots/sleeper_acceleration/sleeper_{n}", f"/plots/soil_acceleration/sleeper_{n}_layer_3"]:
        assert rows.get(e) == len(block), e
    lo, hi = rrd_time_range(path)
    assert lo == pytest.approx(block.time_s[0]) and hi == pytest.approx(block.time_s[-1])


def test_frames_carry_the_snapshots(short_run):
    """The rail strip is the field's deflection (scaled, z up); the wheel turns by its angle."""
    path, block, _ = short_run
    f = block.fields
    k = scene.SceneSettings().scale
    t, strips = rrd_column(path, "/world/rail", "LineStrips3D:strips")
    np.testing.assert_allclose(t, f.time_s, atol=1e-9)
    i = int(np.argmax(f.contact_normal_force_n[:, 0]))  # the impact frame
    pts = np.asarray(strips[i][0])
    np.testing.assert_allclose(pts[:, 2], -k * f.rail_deflection_m[i], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(pts[:, 0], f.window_origin_m[i] + np.arange(pts.shape[0]) * f.node_spacing_m,
                               atol=1e-5)
    _, quats = rrd_column(path, "/world/wheel_0", "Transform3D:quaternion")
    q = np.asarray([qq[0] for qq in quats])
    angle = 2 * np.arctan2(q[:, 1], q[:, 3])
    diff = np.angle(np.exp(1j * (angle - f.wheel_angle_rad[:, 0])))
    assert np.abs(diff).max() < 1e-5


def test_frame_every_decimates(short_scenario, run_sim, tmp_path):
    path = tmp_path / "every3.rrd"
    sim = Simulation(short_scenario)
    block = run_sim(sim, [RerunSink(path, sim, settings=scene.SceneSettings(frame_every=3, plots=False))])
    rows = rrd_entity_rows(path)
    assert rows["/world/rail"] == len(range(0, len(block.fields), 3))
    assert not any(e.startswith("/plots/") for e in rows)
    verify(path)


def test_a_split_goes_on_in_the_same_streams(short_scenario, tmp_path):
    """rerun-sdk keeps every stream a process made until it ends (scene.Streams): the files of a
    split view are written through one recording stream and one blueprint stream, not new ones
    per file (benchmarks/sink_memory.py view --split-s measures what that saves)."""
    sim = Simulation(short_scenario)
    sink = RerunSink(tmp_path / "v.rrd", sim, min_batch_frames=1)
    first = sink.scene.streams
    for i in range(3):
        sink.write(sim.step(200))
        sink.split(tmp_path / f"v_{i + 1}.rrd")
    sink.write(sim.step(200))
    assert sink.scene.streams.data is first.data and sink.scene.streams.blueprint is first.blueprint
    sink.close()
    for path in [tmp_path / "v.rrd", *(tmp_path / f"v_{i + 1}.rrd" for i in range(3))]:
        verify(path)
        assert rrd_entity_rows(path)["/world/rail"] > 0, path  # each file has its own part of the run


def test_no_wall_clock_in_file(short_run):
    """Deterministic content: only the sim_time timeline (no log_time / log_tick)."""
    from rerun.chunk import RrdReader

    names = set()
    for chunk in RrdReader(str(short_run[0])).store().stream().to_chunks():
        names.update(chunk.timeline_names)
    assert names == {"sim_time"}


def test_modes_parse_and_save(short_scenario, tmp_path):
    assert parse_modes("off") == set()
    assert parse_modes("spawn,save") == {"spawn", "save"}
    assert parse_modes("save+serve") == {"save", "serve"}
    with pytest.raises(ValueError, match="allowed"):
        parse_modes("screen")
    with pytest.raises(ValueError):
        parse_modes("off,save")
    sim = Simulation(short_scenario)
    assert RerunSink.for_mode("off", sim) is None
    with pytest.raises(ValueError, match="spawn or serve, not both"):
        RerunSink.for_mode("spawn,serve", sim)
    with pytest.raises(ValueError, match="rerun_scale: -1"):
        RerunSink.for_mode("save", sim, scale=-1.0)
    with pytest.raises(ValueError, match="rerun_calm_every: 0 must be at least 1"):
        RerunSink.for_mode("save", sim, calm_frame_every=0)
    assert parse_bind("127.0.0.1:9876") == ("127.0.0.1", 9876)
    assert parse_bind("[::1]:9000") == ("::1", 9000)
    for bad in ("localhost", "127.0.0.1:0", "127.0.0.1:99999", ":9876", "host:port"):
        with pytest.raises(ValueError, match="rerun_bind: .* is not HOST:PORT"):
            parse_bind(bad)
    sink = RerunSink.for_mode("save", sim, recordings_dir=tmp_path / "recordings", scale=20.0, calm_frame_every=5)
    assert (sink.scene.settings.scale, sink.scene.settings.calm_frame_every) == (20.0, 5)
    block = sim.step(500)
    sink.write(block)
    sink.close()
    assert sink.path.parent == tmp_path / "recordings" and sink.path.suffix == ".rrd"
    verify(sink.path)


@pytest.mark.parametrize("bind", [None, "127.0.0.2"])
def test_serve_listens_on_localhost(short_scenario, tmp_path, bind):
    """By default the server listens on 127.0.0.1 only; a named address is used as given."""
    sim = Simulation(short_scenario)
    port = free_port()
    kw = {} if bind is None else {"bind": bind}
    sink = RerunSink.for_mode("serve,save", sim, path=tmp_path / "s.rrd", port=port, **kw)
    host = bind or "127.0.0.1"
    try:
        assert host in sink.server_uri and str(port) in sink.server_uri
        assert listening_hosts(port) == {host}  # the socket itself, not just the URL
        sink.write(sim.step(200))
    finally:
        sink.close()
    verify(tmp_path / "s.rrd")


def test_connect_streams_to_a_running_viewer(short_scenario, tmp_path):
    """connect + save at once: a headless viewer (ours, on 127.0.0.1) receives the recording."""
    import time

    sim = Simulation(short_scenario)
    try:
        viewer = Viewer(headless=True)
    except RuntimeError as exc:  # pragma: no cover - machines without any Vulkan
        pytest.skip(f"no headless viewer here: {exc}")
    with viewer:
        assert listening_hosts(viewer.port) == {"127.0.0.1"}  # rerun alone would listen on 0.0.0.0
        sink = RerunSink.for_mode("connect,save", sim, path=tmp_path / "c.rrd", url=viewer.url)
        sink.write(sim.step(1000))
        sink.close()
        deadline = time.monotonic() + 20
        while True:
            state = viewer.client.get_state()
            timelines = [tl for r in state.recordings for tl in r.timelines if tl.name == "sim_time"]
            if timelines and timelines[0].end is not None and timelines[0].end >= 9e6:
                break
            assert time.monotonic() < deadline, state
            time.sleep(0.2)
    verify(tmp_path / "c.rrd")


def _group_members(group: int) -> list[int]:
    """Live processes (not zombies) in process group `group`, from /proc."""
    import os

    members = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue  # ended while we looked
        if fields[0] != "Z" and int(fields[2]) == group:
            members.append(int(entry))
    return members


def test_viewer_stop_leaves_no_process():
    """The rerun executable forks the viewer; stop() ends both (it used to leave the viewer)."""
    try:
        viewer = Viewer(headless=True, window_size=(320, 240))
    except RuntimeError as exc:  # pragma: no cover - machines without any Vulkan
        pytest.skip(f"no headless viewer here: {exc}")
    group = viewer.process.pid
    with viewer:
        assert len(_group_members(group)) >= 2, "expected the launcher and the viewer it starts"
    assert _group_members(group) == []


def test_serve_on_a_busy_port_is_a_clear_error(short_scenario):
    import socket

    sim = Simulation(short_scenario)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ValueError, match=f"rerun_bind: cannot listen on 127.0.0.1:{port}"):
            RerunSink.for_mode("serve", sim, port=port)


def test_spawn_without_a_display_is_a_clear_error(short_scenario, monkeypatch):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    sim = Simulation(short_scenario)
    with pytest.raises(ValueError, match="rerun: spawn.*display"):
        RerunSink.for_mode("spawn", sim, port=free_port())
