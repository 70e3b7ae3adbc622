"""The railsim command line as a user runs it: a real subprocess."""

import json
import subprocess
import sys

import pytest


def railsim(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "railsim_node.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_simulate_writes_the_summary(tmp_path):
    out = tmp_path / "summary.json"
    r = railsim("simulate", "--set", "solver.dt_s=1e-5", "--set", "wheel.first_flat_contact_time_s=0.01",
                "--set", "solver.duration_s=0.02", "--summary", str(out))
    assert r.returncode == 0, r.stderr
    summary = json.loads(out.read_text())
    assert summary["steps"] == 2000 and summary["peak_contact_force_n"] > 2e5
    assert "peak contact force" in r.stdout


def test_bad_value_is_one_line_without_traceback():
    r = railsim("simulate", "--set", "track.pad.stiffness_n_m=-3")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "railsim simulate: error: track.pad.stiffness_n_m: -3 is outside the allowed range [100000, 1e+10]"]


def test_missing_scenario_file(tmp_path):
    r = railsim("simulate", "--scenario", str(tmp_path / "nope.yaml"))
    assert r.returncode == 2 and "cannot read" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("option", ["--summary", "--mcap", "--rrd"])
def test_unwritable_output_is_one_line(tmp_path, option):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    r = railsim("simulate", "--set", "solver.duration_s=0.001", option, str(blocker / "out"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("railsim simulate: error: ") and str(blocker) in lines[0], r.stderr
