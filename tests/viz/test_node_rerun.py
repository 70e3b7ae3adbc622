"""The node's `rerun` parameter, end to end: railsim-node in a subprocess (its own ROS_DOMAIN_ID,
confined to loopback like every ROS test) saving an .rrd and serving gRPC at once, its MCAP recording viewed
again; bad values end it with one line."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_common import DDS_CONFINED
from viz_helpers import listening_hosts, mimalloc_purge_delays, rrd_column, verify

from railsim_node.viz import scene
from railsim_node.viz.rrd import rrd_entity_rows, rrd_time_range
from railsim_node.viz.viewer import free_port

NODE = Path(sys.executable).with_name("railsim-node")
FIELD_RATE_HZ, DURATION_S = 200.0, 0.2
# Outside the 1-89 that the ROS and recording tests draw from (tests/ros), still a safe id on
# Linux (its DDS ports stay below the ephemeral range), so their probes never see this node.
DOMAIN_ID = 101


def _node(tmp_path: Path, extra_env: dict | None = None, **params) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), **DDS_CONFINED, **(extra_env or {}))
    env.pop("ROS_LOCALHOST_ONLY", None)
    base = {"dt_s": "1e-5", "duration_s": str(DURATION_S), "output_rate_hz": "2000.0",
            "field_rate_hz": str(FIELD_RATE_HZ), "record_path": "''", "real_time_factor": "0.0"}
    args = [str(NODE), "--ros-args"]
    for k, v in {**base, **params}.items():
        args += ["-p", f"{k}:={v}"]
    return subprocess.Popen(args, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_node_saves_and_serves_at_once(tmp_path):
    port = free_port()
    rrd, mcap = tmp_path / "node.rrd", tmp_path / "node.mcap"
    proc = _node(tmp_path, rerun="save,serve", rerun_path=str(rrd), rerun_bind=f"127.0.0.1:{port}",
                 record_path=str(mcap), rerun_scale="20.0")
    seen: set[str] = set()
    try:
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            seen |= listening_hosts(port)
            time.sleep(0.05)
        out = proc.communicate(timeout=30)[0]
    finally:
        if proc.poll() is None:  # pragma: no cover
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    assert seen == {"127.0.0.1"}, out  # the gRPC server was up during the run, on localhost only
    verify(rrd)
    rows = rrd_entity_rows(rrd)
    assert rows["/world/rail"] == round(DURATION_S * FIELD_RATE_HZ)
    assert rows["/plots/contact_force/wheel_0"] == round(DURATION_S * 2000.0)
    assert rrd_time_range(rrd)[1] == pytest.approx(DURATION_S)
    # The node's own recording carries what the scene needs: `railsim view` rebuilds it.
    from railsim_node.cli import main

    viewed = tmp_path / "viewed.rrd"
    assert main(["view", str(mcap), "-o", str(viewed)]) == 0
    verify(viewed)
    again = rrd_entity_rows(viewed)
    for e in ("/world/rail", "/world/sleepers", "/world/wheel_0", "/world/bogie_0", "/plots/contact_force/wheel_0"):
        assert again[e] == rows[e], e
    # rerun_scale: the node drew the rail 20x, `view` 50x (its default).
    _, live = rrd_column(rrd, "/world/rail", "LineStrips3D:strips")
    _, rebuilt = rrd_column(viewed, "/world/rail", "LineStrips3D:strips")
    z_live, z_rebuilt = np.asarray(live[-1][0])[:, 2], np.asarray(rebuilt[-1][0])[:, 2]
    assert np.abs(z_rebuilt).max() > 0.01
    np.testing.assert_allclose(z_live, z_rebuilt * 20 / scene.SceneSettings().scale, atol=1e-6)


@pytest.mark.parametrize("param, value, words", [("rerun_calm_every", "0", "at least 1")])
def test_bad_rerun_values_end_the_node_with_one_line(tmp_path, param, value, words):
    """One node start (each costs seconds); the other values' messages: test_rerun_sink.py."""
    proc = _node(tmp_path, **{"rerun": "save", param: value})
    out = proc.communicate(timeout=60)[0]
    assert proc.returncode != 0
    errors = [ln for ln in out.splitlines() if "error" in ln.lower()]
    assert len(errors) == 1 and param in errors[0] and words in errors[0], out
    assert "Traceback" not in out
    assert not list(tmp_path.rglob("*.rrd"))


@pytest.mark.parametrize("rerun", [None, "off"])
def test_default_saves_beside_the_recording_and_off_turns_it_off(tmp_path, rerun):
    """The headless default is save: the .rrd takes the recording's name. `-p rerun:=off`,
    unquoted as users type it, reaches the node as the YAML boolean false and means off."""
    mcap = tmp_path / "run.mcap"
    params = {"record_path": str(mcap)} | ({"rerun": rerun} if rerun else {})
    proc = _node(tmp_path, **params)
    out = proc.communicate(timeout=90)[0]
    assert proc.returncode == 0, out
    assert mcap.exists(), out
    if rerun is None:
        verify(mcap.with_suffix(".rrd"))
    else:
        assert not list(tmp_path.rglob("*.rrd")), out


@pytest.mark.parametrize("users_value, used", [(None, "0"), ("250", "250")])
def test_rerun_gives_freed_memory_back_in_the_node(tmp_path, monkeypatch, users_value, used):
    """The node sets MIMALLOC_PURGE_DELAY=0 before rerun loads, unless the user has set it
    (viz/allocator.py: the default 1000 ms kept about 280 MB of a long run's view). Every mimalloc
    in the process prints the value it uses (MIMALLOC_VERBOSE)."""
    monkeypatch.delenv("MIMALLOC_PURGE_DELAY", raising=False)
    extra = {"MIMALLOC_VERBOSE": "1", **({"MIMALLOC_PURGE_DELAY": users_value} if users_value else {})}
    proc = _node(tmp_path, extra, rerun="save", rerun_path=str(tmp_path / "node.rrd"), duration_s="0.005")
    out = proc.communicate(timeout=120)[0]
    assert proc.returncode == 0, out
    delays = mimalloc_purge_delays(out)
    assert delays and set(delays) == {used}, out
