"""Bad input to a train's passage: one line naming the parameter and its allowed range, exit code 2,
and no file written (in the style of tests/hardening/test_bad_input.py)."""

import socket

import pytest

from railsim_node.cli import main

TRAIN = ["--set", "train.layout=train", "--set", "solver.dt_s=1e-4", "--set", "wheel.flats=[]",
         "--instrument-set", "defaults.rate_hz=10000"]


def _refused(tmp_path, capsys, *args) -> str:
    """Run `railsim simulate` with outputs in tmp_path: exit 2, one error line, nothing written."""
    outputs = ["--mcap", str(tmp_path / "p.mcap"), "--summary", str(tmp_path / "p.json")]
    assert main(["simulate", *TRAIN, *args, *outputs]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if ": warning: " not in line]
    assert len(err) == 1, err
    assert not list(tmp_path.iterdir()), list(tmp_path.iterdir())
    return err[0]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("wagons", ["0", "151", "2.5"])
def test_wagons_out_of_range(tmp_path, capsys, wagons):
    line = _refused(tmp_path, capsys, "--set", f"train.wagons={wagons}")
    assert "train.wagons" in line and ("[1, 150]" in line or "whole number" in line)


@pytest.mark.parametrize("start_m", ["10.0", "-150.0"])
def test_a_site_outside_the_track_of_the_passage(tmp_path, capsys, start_m):
    """Behind the leading wheel at t = 0 (its wheels would not all pass it) or too far ahead."""
    line = _refused(tmp_path, capsys, "--set", f"vehicle.start_position_m={start_m}")
    assert line.startswith("railsim simulate: error: instruments: the site") and "allowed range [" in line
    assert f"vehicle.start_position_m = {float(start_m):g} m" in line


@pytest.mark.parametrize("workers", ["-1", "257", "two"])
def test_workers_out_of_range(tmp_path, capsys, workers):
    line = _refused(tmp_path, capsys, "--workers", workers)
    assert "--workers" in line and "[0, 256]" in line


def test_an_unreachable_scheduler(tmp_path, capsys):
    line = _refused(tmp_path, capsys, "--scheduler", f"tcp://127.0.0.1:{_free_port()}")
    assert "--scheduler tcp://127.0.0.1:" in line and "cannot connect" in line


def test_an_instrument_rate_the_probe_rate_cannot_give(tmp_path, capsys):
    line = _refused(tmp_path, capsys, "--instrument-set", "defaults.rate_hz=30000")
    assert "rate_hz" in line


def test_a_missing_instruments_file(tmp_path, capsys):
    line = _refused(tmp_path, capsys, "--instruments", str(tmp_path.parent / "no_such_instruments.yaml"))
    assert "no_such_instruments.yaml" in line


def test_a_3d_scene_of_a_passage(tmp_path, capsys):
    line = _refused(tmp_path, capsys, "--rrd", str(tmp_path / "p.rrd"))
    assert line.startswith("railsim simulate: error: --rrd:") and "--coupled" in line


def test_the_coupled_train_beyond_its_window(tmp_path, capsys):
    """77 wagons: one more than the one-window train of track.window_sleepers = 40 holds."""
    line = _refused(tmp_path, capsys, "--coupled", "--set", "train.wagons=77")
    assert "train.wagons: 77 wagons" in line and "allowed range [1, 76]" in line
