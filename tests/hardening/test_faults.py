"""Faults of the offline run and its files (issue 14): nothing lost, nothing overwritten, no lying
summary. Each test drives a real `railsim` process (signals, SIGKILL, a full tmpfs) and checks the
files with independent readers: mcap's summary against a streaming read without it, and rosbags."""

from __future__ import annotations

import hashlib
import json
import random
import signal
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

from hardening_helpers import RAILSIM, TINY, mount_tmpfs, run_railsim, unmount
from ros_common import ros_env  # noqa: F401  (fixture)
from railsim_node.recording.reader import Recording
from railsim_node.viz.rrd import readable_rrd, rrd_time_range

LONG = ["--set", "solver.dt_s=1e-5", "--set", "solver.duration_s=20", "--set", "output.rate_hz=2000"]


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def start(*argv, **kw):
    import subprocess
    # A background job of a non-interactive shell inherits SIGINT as ignored: restore the default.
    return subprocess.Popen([RAILSIM, *map(str, argv)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), **kw)


def wait_for_growth(proc, path: Path, size: int, timeout: float = 120) -> None:
    """Until `path` exists and holds at least `size` bytes (the run is writing)."""
    deadline = time.monotonic() + timeout
    while not (path.exists() and path.stat().st_size >= size):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{path} did not grow to {size} bytes"
        time.sleep(0.02)


def summary_counts(path: Path) -> Counter:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    topics = {cid: ch.topic for cid, ch in summary.channels.items()}
    return Counter({topics[cid]: n for cid, n in summary.statistics.channel_message_counts.items() if n})


def streamed_counts(path: Path) -> Counter:
    """Messages counted record by record, chunks decompressed and CRC-checked, summary not read."""
    topics, counts = {}, Counter()
    with open(path, "rb") as f:
        for rec in StreamReader(f, skip_magic=False, emit_chunks=False, validate_crcs=True).records:
            if type(rec).__name__ == "Channel":
                topics[rec.id] = rec.topic
            elif isinstance(rec, Message):
                counts[topics[rec.channel_id]] += 1
    return counts


def rosbags_counts(path: Path) -> Counter:
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as reader:
        return Counter(conn.topic for conn, _t, _raw in reader.messages())


def test_a_failing_start_keeps_the_existing_recording(tmp_path):
    """--mcap EXISTING --rrd UNWRITABLE --overwrite: refused before the recording is touched (a
    read-only file system: root may write anywhere else)."""
    ro = tmp_path / "ro"
    mount_tmpfs(ro, "1m", "ro")
    try:
        old = tmp_path / "old.mcap"
        assert run_railsim("simulate", *TINY, "--mcap", old).returncode == 0
        before = digest(old)
        p = run_railsim("simulate", *TINY, "--overwrite", "--mcap", old, "--rrd", ro / "x.rrd")
        assert p.returncode == 2 and "ro" in p.stderr and "Traceback" not in p.stderr, p.stderr
        assert digest(old) == before
        assert sorted(x.name for x in tmp_path.iterdir()) == ["old.mcap", "ro"]
    finally:
        unmount(ro)


def test_sigkill_keeps_the_old_file_and_leaves_a_recoverable_partial(tmp_path):
    old = tmp_path / "run.mcap"
    assert run_railsim("simulate", *TINY, "--mcap", old).returncode == 0
    before = digest(old)
    proc = start("simulate", *LONG, "--overwrite", "--mcap", old)
    partial = tmp_path / "run.mcap.partial"
    wait_for_growth(proc, partial, 300_000)
    proc.kill()
    proc.wait(timeout=30)
    assert digest(old) == before  # the old recording is untouched by the killed run
    assert not Recording(partial).complete
    old.unlink()  # `recover F.partial` writes F: make room for it
    p = run_railsim("recover", partial)
    assert p.returncode == 0, p.stderr
    rec = Recording(old)
    assert rec.complete and rec.message_count > 0 and not partial.exists()
    assert summary_counts(old) == streamed_counts(old)


def test_interrupted_runs_leave_complete_consistent_files(tmp_path):
    """22 runs, SIGINT or SIGTERM at a random moment of the recording (after the file has grown
    to a random size, plus a random delay): each file is complete and its summary's counts are
    what a streaming read and rosbags find; or, never seen but allowed, left without a summary."""
    rng = random.Random(1414)
    outcomes = Counter()
    for i in range(22):
        path = tmp_path / f"run{i}.mcap"
        partial = path.with_name(path.name + ".partial")
        proc = start("simulate", *LONG, "--mcap", path)
        wait_for_growth(proc, partial, rng.randrange(20_000, 600_000))
        time.sleep(rng.uniform(0.0, 0.4))
        proc.send_signal(signal.SIGINT if i % 2 else signal.SIGTERM)
        _out, err = proc.communicate(timeout=120)
        assert "Traceback" not in err, err
        if path.exists():
            assert proc.returncode == 130 and not partial.exists(), err
            counts = summary_counts(path)
            assert counts == streamed_counts(path) == rosbags_counts(path), f"run {i}"
            assert sum(counts.values()) == Recording(path).message_count
            outcomes["complete"] += 1
        else:
            assert not Recording(partial).complete, f"run {i}: a summary, yet not renamed"
            outcomes["no summary"] += 1
    assert outcomes["complete"] >= 20, outcomes


SOLVER_FAILS = ["--set", "solver.dt_s=1e-5", "--set", "solver.duration_s=0.12", "--set", "solver.newton_max_iter=1"]
FAILS_AT_S = 0.08515  # Newton cannot converge in one iteration at the flat's impact


@pytest.fixture(scope="module")
def failed_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("failed")
    out = {"mcap": d / "f.mcap", "rrd": d / "f.rrd", "summary": d / "f.json"}
    p = run_railsim("simulate", *SOLVER_FAILS, "--mcap", out["mcap"], "--rrd", out["rrd"], "--summary", out["summary"])
    out["proc"] = p
    return out


def test_a_solver_failure_is_in_the_summary_and_the_files_are_closed(failed_run):
    p = failed_run["proc"]
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert "Newton" in p.stderr and "at sim time 0.08" in p.stderr
    summary = json.loads(failed_run["summary"].read_text())
    assert summary["status"] == "failed" and "Newton" in summary["error"]
    assert summary["failed_at_s"] == pytest.approx(FAILS_AT_S, abs=2e-5)
    rec = Recording(failed_run["mcap"])
    assert rec.complete and summary_counts(failed_run["mcap"]) == streamed_counts(failed_run["mcap"])
    rrd, warning = readable_rrd(failed_run["rrd"], failed_run["rrd"].parent)
    assert warning is None


def test_a_solver_failure_keeps_the_samples_before_it(failed_run):
    """The file holds the run up to the failure (the failing step() call's samples included)."""
    rec = Recording(failed_run["mcap"])
    stamps = [m.log_time for m in rec.messages(topics=["/railsim/wheel_0/contact_force"])]
    assert stamps and stamps[-1] / 1e9 >= FAILS_AT_S - 1e-4
    span = rrd_time_range(failed_run["rrd"])
    assert span is not None and span[1] >= FAILS_AT_S - 1e-3


@pytest.mark.parametrize("option", ["--mcap", "--rrd"])
def test_a_full_disk_stops_with_one_line_and_keeps_what_was_written(tmp_path, option):
    full = tmp_path / "full"
    mount_tmpfs(full, "2m")
    try:
        target = full / ("run.mcap" if option == "--mcap" else "run.rrd")
        partial = target.with_name(target.name + ".partial")
        proc = start("simulate", *LONG, option, target)
        _out, err = proc.communicate(timeout=600)  # a hang fails here
        assert proc.returncode == 2, err
        ours = [ln for ln in err.splitlines() if ln.startswith("railsim simulate:")]
        assert len(ours) == 1 and "No space left on device" in ours[0] and str(partial) in ours[0], err
        assert "Traceback" not in err, err
        assert not target.exists() and partial.exists()
        if option == "--mcap":
            rec = Recording(partial)  # readable up to the last whole chunk, no summary
            assert not rec.complete and rec.message_count > 0
            fixed = tmp_path / "fixed.mcap"
            assert run_railsim("recover", partial, "-o", fixed).returncode == 0
            assert Recording(fixed).complete
        else:
            rrd, _warning = readable_rrd(partial, tmp_path)
            span = rrd_time_range(rrd)
            assert span is not None and span[1] > 0.01
    finally:
        unmount(full)


def test_a_batch_larger_than_the_room_left_ends_the_run_at_once(tmp_path):
    """A disk with the reserve free and a little more: the first batch of snapshots (1.6 MB here)
    passes the room check, since no batch has been measured yet, and then fills the disk inside
    rerun's writer. That run used to hang for good; it must end with the one line, and what rerun
    wrote before the disk filled must stay readable. The little more (256 KiB) is for the fixed
    geometry (about 130 kB), which rerun's writer thread may or may not have written by the
    check: with 64 KiB, on a loaded machine it was written first and the check refused the batch."""
    from railsim_node.viz.rrd_file import DiskRoom, free_bytes
    full = tmp_path / "full"
    mount_tmpfs(full, "4m")
    try:
        filler = full / "filler"
        with open(filler, "wb") as f:
            f.write(bytes(max(0, free_bytes(filler) - DiskRoom.MIN_RESERVE_BYTES - (256 << 10))))
        target = full / "run.rrd"
        partial = target.with_name(target.name + ".partial")
        proc = start("simulate", *LONG, "--rrd", target)
        _out, err = proc.communicate(timeout=300)  # a hang fails here
        assert proc.returncode == 2, err
        ours = [ln for ln in err.splitlines() if ln.startswith("railsim simulate:")]
        assert len(ours) == 1 and "No space left on device" in ours[0] and str(partial) in ours[0], err
        assert "a batch needs" not in ours[0], err  # rerun's writer met the full disk, not the room check
        assert "Traceback" not in err, err
        rrd, _warning = readable_rrd(partial, tmp_path)
        assert rrd_time_range(rrd) is not None
    finally:
        unmount(full)


def test_snapshot_reads_the_rrd_a_sigkill_left(tmp_path):
    """The .rrd of a killed run is read up to its last whole message (what snapshot shows)."""
    partial = tmp_path / "run.rrd.partial"
    proc = start("simulate", *LONG, "--rrd", tmp_path / "run.rrd")
    wait_for_growth(proc, partial, 400_000)
    proc.kill()
    proc.wait(timeout=30)
    rrd, _warning = readable_rrd(partial, tmp_path)
    span = rrd_time_range(rrd)
    assert span is not None and span[1] > 0.0


def test_replay_warns_when_the_start_offset_is_past_the_end(small_run, ros_env):
    """A 4 ms recording, --start-offset 1: a warning that nothing will be published, exit 0."""
    _domain, env = ros_env
    p = run_railsim("replay", small_run["mcap"], "--start-offset", "1", env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    warning = [ln for ln in p.stderr.splitlines() if "warning" in ln]
    assert len(warning) == 1 and "--start-offset 1 s is past the end" in warning[0], p.stderr
    assert "published 0 messages" in p.stderr
