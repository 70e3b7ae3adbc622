"""railsim-node against bad input and faults (issue 14): start-time parameters, parameter files
and output paths end the node with one line naming the thing and exit 2; run-time SetParameters
from another process are refused with a reason naming the parameter while the node runs on; a
full disk stops the outputs with one line naming the file and a non-zero exit. No traceback, and no
file that existed before is changed (hashes before and after).

Each start-time case is one node start (seconds); the node runs in `tmp_path` (its default
output directory, recordings/, lands there), on its own ROS_DOMAIN_ID, confined to loopback."""

from __future__ import annotations

import hashlib
import re
import subprocess
import time
from pathlib import Path

import pytest
from ros_common import NODE_EXE, Probe, ros_env  # noqa: F401  (ros_env: a pytest fixture)

START_TIMEOUT_S = 90.0  # building the Simulation and loading the compiled kernel, more under load
QUICK = {"duration_s": "0.002", "real_time_factor": "0.0", "record_path": "''", "rerun": "off"}
RANDOM_BYTES = bytes(range(256)) * 4


def _files(root: Path) -> dict[str, str]:
    """name -> sha256 of every file under root (the node's log excepted)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.suffix != ".log"}


def _run_node(env: dict, cwd: Path, params: dict, extra: list[str] = ()) -> subprocess.CompletedProcess:
    args = [str(NODE_EXE), "--ros-args", *extra]
    for k, v in {**QUICK, **params}.items():
        args += ["-p", f"{k}:={v}"]
    return subprocess.run(args, env=env, cwd=cwd, capture_output=True, text=True, timeout=START_TIMEOUT_S)


def _assert_refused(r: subprocess.CompletedProcess, words: list[str], code: int = 2) -> str:
    out = r.stdout + r.stderr
    assert r.returncode == code, out
    assert "Traceback" not in out, out
    errors = [ln for ln in out.splitlines() if "error" in ln.lower()]
    assert len(errors) == 1 and errors[0].startswith("railsim-node: error:"), out
    for w in words:
        assert w in errors[0], (w, errors[0])
    return errors[0]


def _setup_existing(tmp: Path) -> None:
    """Files a careless start could destroy: an old recording, an old view, a file as directory."""
    (tmp / "old.mcap").write_bytes(b"an old recording" * 100)
    (tmp / "old.rrd").write_bytes(b"an old view" * 100)
    (tmp / "paired.rrd").write_bytes(b"the view a recording named paired.mcap would be paired with")
    (tmp / "a_file").write_text("not a directory")
    (tmp / "a_dir").mkdir()
    (tmp / "params").mkdir()


def _params_file(tmp: Path, name: str, content: bytes | str | None) -> str:
    path = tmp / "params" / name
    if content is not None:
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(path)


def _section(body: str, section: str = "railsim_node") -> str:
    return f"{section}:\n  ros__parameters:\n    {body}\n"


# (case id, -p parameters, params file content or None, words the error line must hold)
START_CASES = [
    ("rtf-not-a-number", {"real_time_factor": "fast"}, None, ["real_time_factor", "'fast'", "[0, 10000]"]),
    ("rtf-negative", {"real_time_factor": "-1.0"}, None, ["real_time_factor", "10000"]),
    ("rtf-nan", {"real_time_factor": ".nan"}, None, ["real_time_factor", "10000"]),
    ("chunk-period-too-long", {"chunk_period_s": "5.0"}, None, ["chunk_period_s", "0.5"]),
    ("exit-ack-timeout-negative", {"exit_ack_timeout_s": "-1.0"}, None, ["exit_ack_timeout_s", "[0, 3600]"]),
    ("speed-not-a-number", {"speed_kmh": "fast"}, None, ["speed_kmh", "'fast'", "500"]),
    ("speed-out-of-range", {"speed_kmh": "900.0"}, None, ["speed_kmh", "500"]),
    ("dt-too-large", {"dt_s": "0.5"}, None, ["dt_s", "0.001"]),
    ("misspelt-speed", {"speed_khm": "80.0"}, None, ["speed_khm", "did you mean speed_kmh"]),
    ("misspelt-rtf", {"real_time_facter": "2.0"}, None, ["real_time_facter", "did you mean real_time_factor"]),
    ("start-paused-not-bool", {"start_paused": "maybe"}, None, ["start_paused", "bool"]),
    ("calm-every-float", {"rerun": "save", "rerun_calm_every": "0.5"}, None, ["rerun_calm_every"]),
    ("rerun-bad-mode", {"rerun": "sideways"}, None, ["rerun", "sideways", "save"]),
    ("rerun-bad-bind", {"rerun": "serve", "rerun_bind": "nowhere"}, None, ["rerun_bind", "HOST:PORT"]),
    ("compression", {"record_path": "new.mcap", "record_compression": "bz2"}, None, ["record_compression", "zstd"]),
    ("record-existing", {"record_path": "old.mcap"}, None, ["record_path", "old.mcap", "exists"]),
    ("record-existing-bad-rerun", {"record_path": "old.mcap", "rerun": "save", "rerun_path": "a_file/v.rrd"},
     None, ["record_path", "old.mcap", "exists"]),
    ("record-new-bad-rerun", {"record_path": "new.mcap", "rerun": "save", "rerun_path": "a_file/v.rrd"},
     None, ["rerun_path", "a_file/v.rrd", "not a directory"]),
    ("rerun-existing", {"record_path": "new.mcap", "rerun": "save", "rerun_path": "old.rrd"}, None,
     ["rerun_path", "old.rrd", "exists"]),
    ("rerun-paired-existing", {"record_path": "paired.mcap", "rerun": "save"}, None,  # paired.rrd
     ["rerun_path", "paired.rrd", "exists"]),
    ("record-directory", {"record_path": "a_dir"}, None, ["record_path", "a_dir", "directory"]),
    ("rerun-directory", {"rerun": "save", "rerun_path": "a_dir"}, None, ["rerun_path", "a_dir", "directory"]),
    ("record-under-a-file", {"record_path": "a_file/run.mcap"}, None, ["record_path", "a_file", "not a directory"]),
    ("rerun-same-as-record", {"record_path": "new.mcap", "rerun": "save", "rerun_path": "new.mcap"}, None,
     ["rerun_path", "new.mcap", "record_path"]),
    ("params-missing", {}, None, ["--params-file", "missing.yaml", "no such file"]),
    ("params-not-yaml", {}, "railsim_node: {ros__parameters: [unclosed\n", ["--params-file", "not valid YAML"]),
    ("params-list", {}, "- speed_kmh\n- 80.0\n", ["--params-file", "list", "ros__parameters"]),
    ("params-random-bytes", {}, RANDOM_BYTES, ["--params-file", "not a text"]),
    ("params-empty", {}, "", ["--params-file", "empty"]),
    ("params-no-ros-parameters", {}, "railsim_node:\n  speed_kmh: 80.0\n", ["--params-file", "railsim_node"]),
    ("params-misspelt", {}, _section("speed_khm: 80.0"), ["speed_khm", "did you mean speed_kmh"]),
    ("params-misspelt-all-nodes", {}, _section("dt: 1.0e-5", "/**"), ["dt", "did you mean dt_s"]),
    ("params-bad-type", {}, _section("chunk_period_s: fast"), ["chunk_period_s", "[0.01, 0.5]"]),
    ("params-out-of-range", {}, _section("output_rate_hz: 0.0"), ["output_rate_hz", "1"]),
]


@pytest.mark.parametrize("case, params, content, words", START_CASES, ids=[c[0] for c in START_CASES])
def test_bad_start_is_one_line_exit_2_and_changes_nothing(ros_env, tmp_path, case, params, content, words):
    _setup_existing(tmp_path)
    extra = []
    if case.startswith("params-"):
        name = "missing.yaml" if case == "params-missing" else f"{case}.yaml"
        extra = ["--params-file", _params_file(tmp_path, name, content)]
    before = _files(tmp_path)
    r = _run_node(ros_env[1], tmp_path, params, extra)
    _assert_refused(r, words)
    assert _files(tmp_path) == before  # nothing replaced, nothing half made


def test_misspelt_name_for_another_node_is_not_ours(ros_env, tmp_path):
    """A shared params file: another node's section is not this node's business."""
    _setup_existing(tmp_path)
    f = _params_file(tmp_path, "shared.yaml", _section("duration_s: 0.002") + _section("speed_khm: 80.0", "other_node"))
    r = _run_node(ros_env[1], tmp_path, {}, ["--params-file", f])
    assert r.returncode == 0, r.stdout + r.stderr


# (parameters of one SetParameters request, words its rejection reason must hold)
RUN_TIME_CASES = [
    ({"real_time_factor": "fast"}, ["real_time_factor", "'fast'", "[0, 10000]"]),
    ({"real_time_factor": -1.0}, ["real_time_factor"]),
    ({"real_time_factor": float("inf")}, ["real_time_factor"]),
    ({"chunk_period_s": 10.0}, ["chunk_period_s"]),
    ({"chunk_period_s": True}, ["chunk_period_s"]),
    ({"exit_ack_timeout_s": float("nan")}, ["exit_ack_timeout_s", "3600"]),
    ({"speed_kmh": "fast"}, ["speed_kmh", "500"]),
    ({"speed_kmh": 900.0}, ["speed_kmh"]),
    ({"dt_s": float("nan")}, ["dt_s"]),
    ({"flats": "[{length_m: 0.9}]"}, ["flats", "length_m"]),
    ({"flats": "[unclosed"}, ["flats", "YAML"]),
    ({"speed_khm": 80.0}, ["speed_khm", "did you mean speed_kmh"]),
    ({"record_path": "elsewhere.mcap"}, ["record_path", "start-up only"]),
    ({"rerun": "spawn"}, ["rerun", "start-up only"]),
    ({"start_paused": "maybe"}, ["start_paused", "bool"]),
    ({"rerun_calm_every": 0.5}, ["rerun_calm_every"]),
]


def test_bad_run_time_changes_are_refused_with_the_name_and_the_node_runs_on(ros_env, tmp_path):
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger
    _setup_existing(tmp_path)
    before = _files(tmp_path)
    args = [str(NODE_EXE), "--ros-args"]
    for k, v in {**QUICK, "duration_s": "0.0", "start_paused": "true"}.items():
        args += ["-p", f"{k}:={v}"]
    log = tmp_path / "node.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(args, env=ros_env[1], cwd=tmp_path, stdout=out, stderr=subprocess.STDOUT)
    probe = Probe(ros_env[0])
    names = GetParameters.Request(names=["real_time_factor", "speed_kmh", "dt_s", "record_path"])
    try:
        start = probe.call(GetParameters, "/railsim_node/get_parameters", names, timeout=START_TIMEOUT_S).values
        for values, words in RUN_TIME_CASES:
            req = SetParameters.Request(
                parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
            res = probe.call(SetParameters, "/railsim_node/set_parameters", req, timeout=START_TIMEOUT_S).results
            assert len(res) == 1 and not res[0].successful, (values, res)
            for w in words:
                assert w in res[0].reason, (values, w, res[0].reason)
        assert probe.call(GetParameters, "/railsim_node/get_parameters", names).values == start  # none applied
        assert probe.call(Trigger, "/railsim_node/step").success  # and it still runs
        assert proc.poll() is None
    finally:
        probe.close()
        proc.terminate()
        proc.wait(30)
    text = log.read_text()
    assert "Traceback" not in text, text
    assert _files(tmp_path) == before


def test_connect_to_nothing_says_so_at_start(ros_env, tmp_path):
    """rerun:=connect where no viewer listens: one warning naming rerun_url at start, the run goes
    on (its .rrd, when also saved, is written whole) and ends without rerun's connection errors."""
    import socket
    with socket.socket() as s:  # a port nothing listens on: bound, never listening
        s.bind(("127.0.0.1", 0))
        url = f"rerun+http://127.0.0.1:{s.getsockname()[1]}/proxy"
        started = time.monotonic()
        r = _run_node(ros_env[1], tmp_path, {"rerun": "connect,save", "rerun_path": "v.rrd", "rerun_url": url})
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    warnings = [ln for ln in out.splitlines() if "WARN" in ln]
    assert len(warnings) == 1 and url in warnings[0] and "rerun_url" in warnings[0], out
    assert "gRPC" not in out and "Traceback" not in out, out
    assert time.monotonic() - started < START_TIMEOUT_S
    from railsim_node.viz.rrd import rrd_time_range
    assert rrd_time_range(tmp_path / "v.rrd")[1] == pytest.approx(0.002, abs=1e-4)


# --- a full disk ------------------------------------------------------------------------------

@pytest.fixture
def small_disk(tmp_path):
    """A 4 MB tmpfs (root only): the node fills it within a second of sim time; room enough for
    several batches of the view (the scene stops short of a full disk with 1 MB left)."""
    mount = tmp_path / "disk"
    mount.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mount)], capture_output=True,
                       text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip() or 'not root'}): full-disk case skipped")
    yield mount
    subprocess.run(["umount", "-l", str(mount)], check=False)


FULL_DISK = {"duration_s": "0.0", "dt_s": "1e-5", "record_flush_interval_s": "0.01"}


@pytest.mark.parametrize("outputs", ["mcap", "rrd", "both", "rrd past the reserve"])
def test_full_disk_stops_with_the_file_named_and_keeps_what_was_written(ros_env, tmp_path, small_disk, outputs):
    """The case "rrd past the reserve": the disk has just the view's reserve free, so the first batch of
    1000 snapshots (about 4 MB) fills it inside rerun's writer; the node must still end at once."""
    params = dict(FULL_DISK)
    past_the_reserve = outputs == "rrd past the reserve"
    if past_the_reserve:
        _fill_to_the_reserve(small_disk)
        outputs = "rrd"
    if outputs in ("mcap", "both"):
        params["record_path"] = str(small_disk / "run.mcap")
    if outputs in ("rrd", "both"):
        params.update(rerun="save", rerun_path=str(small_disk / "run.rrd"))
    r = _run_node(ros_env[1], tmp_path, params)  # duration 0: runs until the disk is full
    out = r.stdout + r.stderr
    assert r.returncode != 0 and "Traceback" not in out, out
    errors = [ln for ln in out.splitlines() if "[railsim_node]" in ln and "ERROR" in ln]
    assert len(errors) == 1, out
    assert "No space left on device" in errors[0], out
    assert any(str(small_disk / f"run.{ext}") in errors[0] for ext in ("mcap", "rrd")), out
    assert not (past_the_reserve and "a batch needs" in errors[0]), out  # rerun's writer met it, not the check
    if outputs != "rrd":
        _assert_mcap_recoverable(small_disk / "run.mcap", tmp_path / "recovered.mcap")
    if outputs != "mcap":
        _assert_rrd_has_data(small_disk / "run.rrd")


def _fill_to_the_reserve(disk: Path) -> None:
    """Leave the view's reserve free and 256 KiB more, for the fixed geometry (about 130 kB) that
    rerun's writer thread may write before the first batch's room check (with 64 KiB more, on a
    loaded machine, the check then refused the batch; tests/hardening/test_faults.py)."""
    from railsim_node.viz.rrd_file import DiskRoom, free_bytes
    with open(disk / "filler", "wb") as f:
        f.write(bytes(max(0, free_bytes(disk / "filler") - DiskRoom.MIN_RESERVE_BYTES - (256 << 10))))


def _assert_mcap_recoverable(path: Path, out: Path) -> None:
    """The file ends where the disk did, without a summary claiming more: `railsim recover`
    completes it into a file whose summary matches what a streaming read finds."""
    from mcap.reader import make_reader
    from railsim_node.cli import main
    assert main(["recover", str(path), "-o", str(out)]) == 0
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    with open(out, "rb") as f:
        streamed = sum(1 for _ in make_reader(f).iter_messages())
    assert summary.statistics.message_count == streamed > 100


def _assert_rrd_has_data(path: Path) -> None:
    """What rerun wrote before the disk filled is readable (its whole messages): `rerun rrd stats`
    finds chunks beyond the static ones (the run's frames and plots)."""
    r = subprocess.run([str(NODE_EXE.with_name("rerun")), "rrd", "stats", str(path)], capture_output=True,
                       text=True, timeout=60)
    counts = dict(re.findall(r"^(num_chunks|num_static) = ([\d ]+)$", r.stdout, re.MULTILINE))
    assert r.returncode == 0 and len(counts) == 2, r.stdout + r.stderr
    assert int(counts["num_chunks"].replace(" ", "")) > int(counts["num_static"].replace(" ", "")), r.stdout
