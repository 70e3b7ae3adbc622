"""`railsim simulate` of a train: its whole passage by default, in this process, on local worker
processes and on Dask with the same bytes, its MCAP layout read back with an independent reader
(rosbags), the ground truth in the file, beside it and in the summary.

The scenario is short and coarse (dt 1e-4, round wheels, drawn payloads): what is asserted holds
for any physics of the groups (file layout, identity between where the groups ran, the truth's
content), not a figure of today's model."""

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from railsim_node.cli import main
from railsim_node.commands import passage_run
from railsim_node.passage.truth import instrument_positions_m, truth_rows
from railsim_node.instruments import load_instruments
from railsim_node.sim import load_scenario
from railsim_node.sim.train_wheels import drawn_wheels

WAGONS = 2
SETS = ["train.layout=train", f"train.wagons={WAGONS}", "solver.dt_s=1e-4", "wheel.flats=[]",
        "train.loads={seed: 3}", "vehicle.speed_kmh=90"]
INSTRUMENT_SETS = ["defaults.rate_hz=10000"]
PREFIX = "/railsim/instruments"


def _args(*extra) -> list[str]:
    out = ["simulate"]
    for s in SETS:
        out += ["--set", s]
    for s in INSTRUMENT_SETS:
        out += ["--instrument-set", s]
    return out + [str(a) for a in extra]


def _run(tmp_path: Path, name: str, *extra) -> tuple[Path, Path]:
    """Into tmp_path/name/passage.*: the same file names (the rosbag2 metadata names the file)."""
    (tmp_path / name).mkdir()
    mcap, summary = tmp_path / name / "passage.mcap", tmp_path / name / "passage.json"
    assert main(_args("--mcap", mcap, "--summary", summary, *extra)) == 0
    return mcap, summary


def _without_wall_times(summary: dict) -> dict:
    """The summary less what depends on the machine (wall-clock and CPU times, where the groups ran)."""
    out = {k: v for k, v in summary.items() if k not in ("wall_time_s", "real_time_factor", "group_wall_time_s", "where")}
    out["groups"] = [{k: v for k, v in g.items() if k not in ("wall_time_s", "cpu_time_s")} for g in summary["groups"]]
    return out


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("serial")
    return _run(tmp, "serial", "--workers", "1")


def test_the_passage_is_one_mcap_with_the_site_topics_the_detector_and_the_truth(serial):
    mcap, summary_path = serial
    truth_file = mcap.with_name("passage.truth.csv")
    assert truth_file.exists() and not list(mcap.parent.glob("*.partial"))
    summary = json.loads(summary_path.read_text())
    n_wheels = 4 * WAGONS
    config = load_instruments(None, INSTRUMENT_SETS)
    from rosbags.highlevel import AnyReader
    with AnyReader([mcap]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        data = {}
        for c, t, raw in reader.messages():
            data.setdefault(c.topic, []).append((t, reader.deserialize(raw, c.msgtype)))
    expected = {"/railsim/scenario", "/railsim/train/ground_truth", "/clock", f"{PREFIX}/config", f"{PREFIX}/detector"}
    for spec in config.instruments:
        expected |= {f"{PREFIX}/{spec.name}/{s}" for s in
                     {"shear_bridge": ("load", "strain"), "load_cell": ("force",)}.get(spec.kind, ("imu",))}
    assert set(types) == expected  # no per-wheel topics
    assert types["/railsim/train/ground_truth"] == "std_msgs/msg/String"
    assert types[f"{PREFIX}/crib_4/load"] == "geometry_msgs/msg/WrenchStamped"
    # the site's signals over the whole passage: from the first sample to the passage's end
    end_ns = round(summary["passage"]["end_s"] * 1e9)
    load = data[f"{PREFIX}/crib_4/load"]
    assert load[0][0] == 100_000 and abs(load[-1][0] - end_ns) <= 100_000  # 10 kHz
    assert all(b[0] - a[0] == 100_000 for a, b in zip(load, load[1:]))
    clock = [t for t, _ in data["/clock"]]
    assert clock == sorted(clock) and clock[-1] == end_ns
    # one DiagnosticStatus per wheel, each wheel once, in train order
    statuses = [s for _, m in data[f"{PREFIX}/detector"] for s in m.status]
    assert [s.name for s in statuses] == [f"railsim wheel detector: wheel {i}" for i in range(n_wheels)]
    # the ground truth: topic, attachment and the CSV beside the file hold the same text
    text = truth_file.read_text()
    assert [m.data for _, m in data["/railsim/train/ground_truth"]] == [text]
    with mcap.open("rb") as f:
        attachments = {a.name: a for a in make_reader(f).iter_attachments()}
    assert attachments["ground_truth.csv"].data.decode() == text
    assert attachments["ground_truth.csv"].media_type == "text/csv"
    # the summary: every wheel with its detector load, and the truth
    assert [w["wheel"] for w in summary["instruments"]["wheels"]] == list(range(n_wheels))
    assert all(w["complete"] and w["bridges_measured"] > 0 for w in summary["instruments"]["wheels"])
    assert [w["wheel"] for w in summary["wheels"]] == list(range(n_wheels))
    assert summary["truth"] == _csv_rows(text, like=summary["truth"])
    # each wagon ran with its own (drawn) payload: the detector's static loads are the truth's
    truth_loads = [r["static_load_n"] for r in summary["truth"]]
    assert len(set(truth_loads)) > 1
    assert [w["static_load_n"] for w in summary["instruments"]["wheels"]] == pytest.approx(truth_loads, rel=1e-12)
    assert "solver.duration_s is not used" in summary["passage"]["solver_duration_s"]
    assert summary["status"] == "complete" and summary["sim_time_s"] == pytest.approx(summary["passage"]["end_s"])


def _csv_rows(text: str, like: list[dict]) -> list[dict]:
    """The CSV's rows with the types of `like` (the summary's truth)."""
    rows = list(csv.DictReader(io.StringIO(text)))
    kinds = {k: type(v) for k, v in like[0].items()}
    return [{k: (None if v == "" else kinds[k](v) if kinds[k] is not type(None) else v) for k, v in r.items()}
            for r in rows]


def test_the_truth_table_lists_every_wheel_with_its_wagon_load_flats_and_passing_times():
    sc = load_scenario(None, ["train.layout=train", "train.wagons=3", "train.loads={seed: 1}",
                              "train.wheel_flats={seed: 4, share_flat: 0.5, flats_per_wheel: 2}",
                              "train.wheels=[{index: 5, flats: [], extra_load_n: 2000.0}]"])
    config = load_instruments(None)
    rows = truth_rows(sc, config)
    assert [r["wheel"] for r in rows] == list(range(12))
    assert [r["wagon"] for r in rows] == [w // 4 for w in range(12)]
    assert [r["axle_in_wagon"] for r in rows] == [w % 4 for w in range(12)]
    assert rows[5]["n_flats"] == 0 and rows[5]["extra_load_n"] == 2000.0 and rows[5]["flat1_length_m"] is None
    assert rows[5]["static_load_n"] > rows[4]["static_load_n"]  # same bogie, 2 kN more
    drawn = {w.index: w.flats for w in drawn_wheels(sc) if w.index != 5}  # wheel 5 made round
    assert len(drawn) >= 5 and [r["wheel"] for r in rows if r["n_flats"]] == sorted(drawn)
    for i, flats in drawn.items():
        r = rows[i]
        assert r["n_flats"] == 2 and r["first_flat_contact_time_s"] is not None
        for k, f in enumerate(flats, start=1):
            assert (r[f"flat{k}_length_m"], r[f"flat{k}_shape"], r[f"flat{k}_angle_deg"]) == \
                (f.length_m, f.shape, f.angle_deg)
            assert 0 < r[f"flat{k}_depth_m"] < f.length_m
    assert all(r["flat2_length_m"] is None and r["first_flat_contact_time_s"] is None
               for r in rows if not r["n_flats"])
    assert len({r["payload_kg"] for r in rows}) == 3 and len({r["payload_kg"] for r in rows[:4]}) == 1  # per wagon
    x = instrument_positions_m(config, sc)
    v = sc.vehicle.speed_m_s
    for r in rows:
        for name, xm in x.items():  # x(t) = start + offset + v t: over the instrument at t
            assert sc.vehicle.start_position_m + r["offset_m"] + v * r[f"t_{name}_s"] == pytest.approx(xm)
    assert rows[4]["offset_m"] == pytest.approx(-sc.train.wagon_length_m)


def test_local_workers_and_dask_give_the_serial_bytes(serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    mcap, summary_path = serial
    local_mcap, local_summary = _run(tmp_path, "local", "--workers", "2")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1") as cluster:
        dask_mcap, dask_summary = _run(tmp_path, "dask", "--scheduler", cluster.scheduler_address)
        with distributed.Client(cluster.scheduler_address) as client:
            executed = client.run(lambda dask_worker: dask_worker.state.executed_count)
    assert sum(executed.values()) == WAGONS  # every group ran on the cluster
    reference = _without_wall_times(json.loads(summary_path.read_text()))
    for path, summary in ((local_mcap, local_summary), (dask_mcap, dask_summary)):
        assert path.read_bytes() == mcap.read_bytes()
        assert _without_wall_times(json.loads(summary.read_text())) == reference
        assert path.with_name("passage.truth.csv").read_text() == mcap.with_name("passage.truth.csv").read_text()
    assert "2 local worker processes" in json.loads(local_summary.read_text())["where"]


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text()
    except OSError:  # gone meanwhile
        return ""


def test_a_killed_worker_is_replaced_and_its_group_rerun(serial, tmp_path):
    """SIGKILL one of two worker processes while the passage runs: its groups run again on a fresh
    pool and the recording is the serial one, byte for byte."""
    mcap, _ = serial
    out = tmp_path / "passage.mcap"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "railsim_node.cli", *_args("--mcap", out, "--workers", "2")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120
    workers = []
    # the pool's processes: the resource tracker and the two workers are children of the command
    while proc.poll() is None and time.monotonic() < deadline:
        workers = [p for p in _children(proc.pid) if "spawn_main" in _cmdline(p)]
        if len(workers) == 2:
            break
        time.sleep(0.05)  # polling for the workers to exist (no event to wait on from outside)
    assert len(workers) == 2, proc.communicate()
    os.kill(workers[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    assert "a worker process died; rerunning" in stdout
    assert out.read_bytes() == mcap.read_bytes()


def test_a_passage_that_cannot_finish_leaves_only_partial_files(tmp_path, monkeypatch, capsys):
    """A worker failure that is not rerun: one line, exit 2, nothing that looks complete."""
    from contextlib import contextmanager

    from railsim_node.commands import CommandError

    @contextmanager
    def dying(workers, scheduler=None, tasks=None):
        def map_(fn, tasks):
            tasks = iter(tasks)
            yield fn(next(tasks))  # the first group comes back, then the workers are gone
            raise CommandError("--workers: a worker process died again (killed or out of memory)")
        yield map_

    monkeypatch.setattr(passage_run, "ordered_map", dying)
    mcap, summary = tmp_path / "cut.mcap", tmp_path / "cut.json"
    assert main(_args("--mcap", mcap, "--summary", summary, "--workers", "2")) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if ": warning: " not in line]
    assert len(errors) == 1 and "error: --workers" in errors[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.mcap.partial"]


def test_the_coupled_train_and_the_single_wheel_run_as_before(tmp_path, capsys):
    summary = tmp_path / "coupled.json"
    assert main(_args("--coupled", "--set", "solver.duration_s=0.002", "--summary", summary)) == 0
    s = json.loads(summary.read_text())
    assert "mode" not in s and s["steps"] == 20 and len(s["wheels"]) == 4 * WAGONS
    assert "scenario paper_2014: 0.0020 s simulated" in capsys.readouterr().out
    assert main(["simulate", "--set", "solver.dt_s=1e-4", "--set", "solver.duration_s=0.002",
                 "--summary", str(tmp_path / "single.json")]) == 0
    assert "mode" not in json.loads((tmp_path / "single.json").read_text())


def test_a_cut_passage_recording_recovers_with_its_ground_truth(serial, tmp_path):
    mcap, _ = serial
    data = mcap.read_bytes()
    cut = tmp_path / "passage.mcap.partial"
    cut.write_bytes(data[: len(data) * 3 // 4])
    assert main(["recover", str(cut)]) == 0
    with (tmp_path / "passage.mcap").open("rb") as f:
        reader = make_reader(f)
        attachments = {a.name: a.data.decode() for a in reader.iter_attachments()}
    assert attachments == {"ground_truth.csv": mcap.with_name("passage.truth.csv").read_text()}


def test_every_wagon_of_a_passage_carries_its_own_payload():
    """Explicit payloads of later wagons and drawn ones reach the wagons' groups (the static loads
    the detector divides by are the ground truth's)."""
    from railsim_node.instruments.instrument_set import probes_for
    from railsim_node.passage import plan_passage
    config = load_instruments(None)
    for extra in ["train.loads={seed: 3}", "train.payloads=[{wagon: 2, payload_kg: 50000.0}]"]:
        sc = load_scenario(None, ["train.layout=train", "train.wagons=3", extra])
        plan = plan_passage(sc, probes_for(config, sc), config.probe_every)
        truth = [r["static_load_n"] for r in truth_rows(sc, config)]  # the whole train's vehicle
        assert len(set(truth)) > 1
        assert list(plan.static_wheel_load_n) == pytest.approx(truth, rel=1e-12)
        by_wagon = truth_rows(sc, config, plan)  # what a passage writes: from the plan, wagon by wagon
        assert [r["static_load_n"] for r in by_wagon] == pytest.approx(truth, rel=1e-12)
        assert [r["offset_m"] for r in by_wagon] == pytest.approx([r["offset_m"] for r in truth_rows(sc, config)])


def test_sigint_stops_a_passage_between_two_groups_with_whole_files(tmp_path):
    """As any offline run: the signal is acted on between two groups, the files are closed whole
    and say how far they got (summary status "interrupted"), exit code 130."""
    mcap, summary = tmp_path / "p.mcap", tmp_path / "p.json"
    args = [a if a != f"train.wagons={WAGONS}" else "train.wagons=3" for a in _args("--mcap", mcap, "--summary",
                                                                                    summary, "--workers", "1")]
    proc = subprocess.Popen([sys.executable, "-m", "railsim_node.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    partial = tmp_path / "p.mcap.partial"
    deadline = time.monotonic() + 300
    while proc.poll() is None and not partial.exists() and time.monotonic() < deadline:
        time.sleep(0.05)  # the recording is opened once the first group is in (no event to wait on)
    assert partial.exists(), proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    s = json.loads(summary.read_text())
    assert s["status"] == "interrupted" and s["passage"]["groups_run"] < 3
    assert s["sim_time_s"] < s["passage"]["end_s"]
    with mcap.open("rb") as f:
        assert make_reader(f).get_summary() is not None  # closed whole
    assert not partial.exists()


# A real solver failure, cheap: Newton gets two iterations, enough for round wheels at dt 1e-4 but
# not at a flat's impact; the flat is on the last wagon's leading wheel (4 wagons), so group 0
# (wagons 0, 1) runs whole and group 1 (core wagon 1, holding wagon 3 within the flats' two-wagon
# reach) fails at the impact.
FAILING = ["train.wheels=[{index: 12, flats: [{length_m: 0.1}]}]", "solver.newton_max_iter=2"]


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_group_whose_solver_fails_is_one_line_exit_2_and_no_complete_output(tmp_path, capsys, workers):
    mcap, summary = tmp_path / "f.mcap", tmp_path / "f.json"
    args = [a if a != f"train.wagons={WAGONS}" else "train.wagons=4"
            for a in _args("--mcap", mcap, "--summary", summary, "--workers", workers)]
    for s in FAILING:
        args += ["--set", s]
    assert main(args) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if ": warning: " not in line]
    assert len(errors) == 1, errors
    assert errors[0].startswith("railsim simulate: error: wheel group 1 (wheels 4-7) failed ")
    assert "Newton-Raphson did not converge" in errors[0] and "at sim time" in errors[0], errors
    # no file that looks complete: the recording without its summary, the summary marked failed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.json", "f.mcap.partial"]
    assert not (tmp_path / "f.mcap.partial").read_bytes().endswith(b"\x89MCAP0\r\n")  # no footer: not closed
    s = json.loads(summary.read_text())
    assert s["status"] == "failed" and s["error"].startswith("wheel group 1 (wheels 4-7) failed")
    assert s["passage"]["groups_run"] == 1 and s["sim_time_s"] < s["failed_at_s"] < s["passage"]["end_s"]
    assert "truth" in s and "%.6f s" % s["failed_at_s"] in errors[0]
