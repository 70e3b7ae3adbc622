"""Soak: railsim-node for a long run, recording and saving the 3D view, its memory and CPU watched.

    .venv/bin/python benchmarks/soak_node.py                # 30 minutes, files in a temporary directory
    .venv/bin/python benchmarks/soak_node.py --minutes 5 --settle-minutes 1 --out soak/
    .venv/bin/python benchmarks/soak_node.py --minutes 8 --settle-minutes 2 --no-view   # the recording alone

The node runs at real_time_factor 1, dt 1e-5, recording (record_path) and rerun:=save, until
stopped. Every --sample-s seconds the node process's resident memory and CPU time (psutil) are
read against its sim time (/diagnostics, from a probe node in this process). At the end the node
is stopped with SIGINT and the files are checked: `rerun rrd verify` on the .rrd, and the MCAP's
summary statistics against a streaming count of its messages.

Printed, from --settle-minutes (default 5: start-up, JIT and allocator warm-up are over) to the
last sample: RSS first/last and its slope (MB per minute, and MB per simulated second, which a
loaded machine does not change: what grows per message or per chunk grows per simulated second;
anonymous memory beside it, the heaps without mapped files), CPU seconds per simulated second
(first/last minute of the window, and its slope per minute), the achieved real-time factor and the
file checks. A leak shows as a positive RSS slope; a cost that grows with the run length as a
positive CPU slope. --no-record / --no-view turn a sink off, to tell their shares apart. --heaps
runs the node under a probe thread (this script, `--node-probe`) that reads its heaps as
sink_memory.py does: glibc's malloc (rclpy, Fast DDS, Python's large objects), the rest of the
anonymous memory (mimalloc: rerun and pyarrow; Python's small-object arenas) and, with
--tracemalloc (slower), the Python heap and, every minute, where it grew since the first minute
(python_growth.txt beside the files).
Exit code 0 when the files are complete and consistent, 1 otherwise.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import tracemalloc
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import psutil

REPO = Path(__file__).resolve().parents[1]
NODE = Path(sys.executable).with_name("railsim-node")
RERUN = Path(sys.executable).with_name("rerun")
DDS_PROFILE = REPO / "msgs_config" / "fastdds_localhost.xml"
STOP_TIMEOUT_S = 60.0
VERIFY_TIMEOUT_S = 1800.0  # `rerun rrd verify` of a 30-minute soak's .rrd: about 30 CPU minutes here
TOP_EVERY_S = 60.0  # --tracemalloc: how often the probe writes where the Python heap grew


@dataclass(frozen=True)
class Sample:
    wall_s: float
    sim_s: float
    rss_mb: float
    anon_mb: float  # of which anonymous memory (heaps, not mapped files)
    cpu_s: float
    glibc_mb: float = float("nan")  # --heaps: glibc's malloc, from the node's probe thread
    python_mb: float = float("nan")  # --tracemalloc: the Python heap


def _args(argv):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0, help="length of the soak (wall time)")
    p.add_argument("--settle-minutes", type=float, default=5.0, help="start of the window the figures cover")
    p.add_argument("--sample-s", type=float, default=5.0, help="seconds between samples")
    p.add_argument("--out", type=Path, default=None, help="directory for the files (default: a temporary one, "
                                                          "removed at the end)")
    p.add_argument("--no-record", action="store_true", help="record_path:='' (to tell the sinks' share apart)")
    p.add_argument("--no-view", action="store_true", help="rerun:=off")
    p.add_argument("--split-s", type=float, default=0.0,
                   help="record_split_duration_s (sim seconds; 0: one file each): a split recording's .rrd "
                        "splits with it, which frees what each writer keeps per chunk at every split")
    # Its own domain: not one the tests (1-89) or the other benchmarks use (tests/ros_common.py).
    p.add_argument("--domain", type=int, default=94, choices=range(94, 101), metavar="94-100",
                   help="ROS_DOMAIN_ID of the node and its probe (another for each soak run at once)")
    p.add_argument("-p", dest="params", action="append", default=[], metavar="NAME:=VALUE",
                   help="another node parameter (e.g. -p output_rate_hz:=2000.0)")
    p.add_argument("--check-files", type=int, default=0, metavar="N",
                   help="check N of a split run's files of each kind, spread evenly, the first and last "
                        "among them (0: all; `rerun rrd verify` takes minutes per 86 MB file)")
    p.add_argument("--heaps", action="store_true", help="also sample the node's glibc heap (a probe thread in it)")
    p.add_argument("--tracemalloc", action="store_true", help="with --heaps: also the Python heap (slows the node)")
    a = p.parse_args(argv)
    if not (a.minutes > 0 and 0 <= a.settle_minutes < a.minutes and a.sample_s > 0 and a.split_s >= 0
            and a.check_files >= 0):
        p.error("--minutes > 0, 0 <= --settle-minutes < --minutes, --sample-s > 0, --split-s >= 0 and "
                "--check-files >= 0")
    return a


def _env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
               FASTRTPS_DEFAULT_PROFILES_FILE=str(DDS_PROFILE), FASTDDS_DEFAULT_PROFILES_FILE=str(DDS_PROFILE))
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


class SimClock:
    """The node's sim time, from its /diagnostics (a private rclpy context)."""

    def __init__(self, domain: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        self._rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node(f"soak_probe_{os.getpid()}", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.sim_s: float | None = None
        self.state = ""
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)

    def _on_diag(self, msg) -> None:
        values = {kv.key: kv.value for kv in msg.status[0].values}
        self.sim_s, self.state = float(values["sim_time_s"]), values.get("state", "")

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.ctx)


def _slope_per_min(t_s: np.ndarray, y: np.ndarray) -> float:
    return float(np.polyfit(t_s / 60.0, y, 1)[0]) if len(t_s) > 1 else float("nan")


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.polyfit(x, y, 1)[0]) if len(x) > 1 and np.ptp(x) > 0 else float("nan")


def _anon_mb(pid: int) -> float:
    """RssAnon of the process (Linux), MB: what grows when a heap does."""
    with open(f"/proc/{pid}/status") as f:
        kb = next(int(line.split()[1]) for line in f if line.startswith("RssAnon:"))
    return kb * 1024 / 1e6


def _node_with_probe(argv: list[str]) -> None:
    """`soak_node.py --node-probe FILE SAMPLE_S TRACE --ros-args ...`: railsim-node in this process,
    a daemon thread writing "anon glibc python" (MB) to FILE every SAMPLE_S s (replaced whole)."""
    probe, sample_s, trace, ros_args = Path(argv[0]), float(argv[1]), argv[2] == "1", argv[3:]
    from sink_memory import heaps_mb
    if trace:
        tracemalloc.start()

    def sample() -> None:
        first, taken = None, time.monotonic()
        while True:
            tmp = probe.with_suffix(".tmp")
            tmp.write_text(" ".join(f"{mb:.3f}" for mb in heaps_mb()))
            tmp.replace(probe)
            if trace and time.monotonic() - taken >= TOP_EVERY_S:  # where the Python heap grew
                snap, taken = tracemalloc.take_snapshot(), time.monotonic()
                if first is None:
                    first = snap
                else:
                    top = snap.compare_to(first, "lineno")[:10]
                    probe.with_name("python_growth.txt").write_text("\n".join(map(str, top)) + "\n")
            time.sleep(sample_s)
    threading.Thread(target=sample, daemon=True).start()
    from railsim_node.ros.node import main as node_main
    sys.argv = [str(NODE), *ros_args]
    node_main()


def _probe_mb(probe: Path | None) -> tuple[float, float]:
    """The node's latest (glibc, python) heap sample, or nan."""
    try:
        _anon, glibc, python = map(float, probe.read_text().split())
        return glibc, python
    except (AttributeError, OSError, ValueError):
        return float("nan"), float("nan")


def _report(samples: list[Sample], settle_s: float, split_s: float) -> None:
    window = [s for s in samples if s.wall_s >= settle_s]
    if len(window) < 3:
        print(f"too few samples after {settle_s:g} s ({len(window)}): run longer or settle earlier")
        return
    t = np.array([s.wall_s for s in window])
    sim = np.array([s.sim_s for s in window])
    rss = np.array([s.rss_mb for s in window])
    anon = np.array([s.anon_mb for s in window])
    cpu = np.array([s.cpu_s for s in window])
    d_sim, d_cpu = np.diff(sim), np.diff(cpu)
    ok = d_sim > 0
    ratio, t_mid = d_cpu[ok] / d_sim[ok], 0.5 * (t[1:] + t[:-1])[ok]

    def minute(edge: str) -> float:
        sel = t_mid <= t_mid[0] + 60 if edge == "first" else t_mid >= t_mid[-1] - 60
        return float(np.sum(d_cpu[ok][sel]) / np.sum(d_sim[ok][sel]))

    print(f"window: {t[0] / 60:.2f} to {t[-1] / 60:.2f} min of wall time, {sim[0]:.3f} to {sim[-1]:.3f} s of sim "
          f"time, {len(window)} samples")
    print(f"RSS: {rss[0]:.1f} MB first, {rss[-1]:.1f} MB last, max {rss.max():.1f} MB, "
          f"slope {_slope_per_min(t, rss):+.3f} MB/min")
    # Per simulated second: what a leak per message or per chunk costs, whatever the machine's load.
    print(f"RSS slope per simulated second: {_slope(sim, rss):+.4f} MB/s (anonymous memory "
          f"{anon[0]:.1f} -> {anon[-1]:.1f} MB, {_slope(sim, anon):+.4f} MB/s)")
    glibc = np.array([s.glibc_mb for s in window])
    if np.isfinite(glibc).all():
        python = np.array([s.python_mb for s in window])
        print(f"  per simulated second: glibc heap {glibc[0]:.1f} -> {glibc[-1]:.1f} MB, {_slope(sim, glibc):+.4f} MB/s;"
              f" the rest (mimalloc, Python's small objects) {_slope(sim, anon - glibc):+.4f} MB/s; Python heap "
              f"{_slope(sim, python) if np.isfinite(python).all() else float('nan'):+.4f} MB/s")
    print(f"CPU per simulated second: {minute('first'):.2f} s first minute, {minute('last'):.2f} s last minute, "
          f"{(cpu[-1] - cpu[0]) / (sim[-1] - sim[0]):.2f} s over the window, "
          f"slope {_slope_per_min(t_mid, ratio):+.4f} s/s per min")
    if split_s > 0:
        _report_files(sim, rss, split_s)
    print(f"achieved real-time factor over the window: {(sim[-1] - sim[0]) / (t[-1] - t[0]):.3f}")


def _report_files(sim: np.ndarray, rss: np.ndarray, split_s: float) -> None:
    """Split files make RSS a sawtooth, one tooth per file; the mean over each file's samples
    (whole files in the window only) shows the trend without the tooth."""
    part = np.floor(sim / split_s).astype(int)
    whole = np.unique(part)[1:-1]  # the window cuts the first and last file
    if len(whole) < 3:
        print(f"too few whole files in the window ({len(whole)}) for a trend of their mean RSS")
        return
    centre = (whole + 0.5) * split_s
    means = np.array([rss[part == k].mean() for k in whole])
    print(f"mean RSS per file, {len(whole)} whole files (parts {whole[0]}-{whole[-1]}): {means.min():.1f} to "
          f"{means.max():.1f} MB, first {means[0]:.1f}, last {means[-1]:.1f}, "
          f"slope {_slope(centre, means):+.4f} MB per simulated second")


def _files(path: Path) -> list[Path]:
    """`path`, or a split run's <stem>_<i> files in order."""
    split = sorted(path.parent.glob(f"{path.stem}_[0-9]*{path.suffix}"), key=lambda p: int(p.stem.rpartition("_")[2]))
    return split or [path]


def _spread(paths: list[Path], n: int) -> list[Path]:
    """n of `paths` evenly spread, the first and the last among them (all of them for n = 0)."""
    if n == 0 or n >= len(paths):
        return paths
    return [paths[i] for i in sorted({round(k * (len(paths) - 1) / max(n - 1, 1)) for k in range(n)})]


def _check_all(paths: list[Path], check, n: int) -> bool:
    chosen = _spread(paths, n)
    if len(chosen) < len(paths):
        print(f"checking {len(chosen)} of {len(paths)} files: {', '.join(p.name for p in chosen)}")
    return all([check(p) for p in chosen])  # a list: every chosen file is checked and printed


def _check_mcap(path: Path) -> bool:
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    with open(path, "rb") as f:
        streamed = sum(1 for _ in make_reader(f).iter_messages())
    claimed = summary.statistics.message_count if summary and summary.statistics else None
    good = claimed == streamed
    print(f"MCAP {path}: {path.stat().st_size / 1e6:.1f} MB, summary {claimed} messages, streaming read "
          f"{streamed}: {'consistent' if good else 'INCONSISTENT'}")
    return good


def _check_rrd(path: Path) -> bool:
    try:
        r = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True,
                           timeout=VERIFY_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        print(f"RRD {path}: {path.stat().st_size / 1e6:.1f} MB, `rerun rrd verify` did not finish within "
              f"{VERIFY_TIMEOUT_S:g} s: not verified")
        return False
    print(f"RRD {path}: {path.stat().st_size / 1e6:.1f} MB, `rerun rrd verify` exit {r.returncode}"
          + (f": {(r.stdout + r.stderr).strip().splitlines()[-1]}" if r.returncode else ""))
    return r.returncode == 0


def main(argv=None) -> int:
    a = _args(argv)
    out = a.out or Path(tempfile.mkdtemp(prefix="railsim-soak-"))
    out.mkdir(parents=True, exist_ok=True)
    mcap, rrd = out / "soak.mcap", out / "soak.rrd"
    env = _env(a.domain)
    params = ["real_time_factor:=1.0", "dt_s:=1e-5", "duration_s:=0.0",
              "record_path:=''" if a.no_record else f"record_path:={mcap}",
              *(["rerun:=off"] if a.no_view else ["rerun:=save", f"rerun_path:={rrd}"]),
              *([f"record_split_duration_s:={a.split_s}"] if a.split_s > 0 else []), *a.params]
    ros_args = ["--ros-args", *(x for prm in params for x in ("-p", prm))]
    probe = out / "heaps.txt" if a.heaps else None
    cmd = ([sys.executable, __file__, "--node-probe", str(probe), str(a.sample_s), str(int(a.tracemalloc)), *ros_args]
           if a.heaps else [str(NODE), *ros_args])
    print("node:", " ".join(cmd), flush=True)
    log = open(out / "node.log", "w")
    proc = subprocess.Popen(cmd, env=env, cwd=out, stdout=log, stderr=subprocess.STDOUT)
    clock = SimClock(a.domain)
    samples: list[Sample] = []
    try:
        ps = psutil.Process(proc.pid)
        while clock.sim_s is None and proc.poll() is None:
            clock.spin_for(0.2)  # until the node is up
        started = time.monotonic()
        while proc.poll() is None and time.monotonic() - started < a.minutes * 60:
            clock.spin_for(a.sample_s)
            try:
                cpu = ps.cpu_times()
                sample = Sample(time.monotonic() - started, clock.sim_s, ps.memory_info().rss / 1e6,
                                _anon_mb(proc.pid), cpu.user + cpu.system, *_probe_mb(probe))
            except (psutil.NoSuchProcess, FileNotFoundError, StopIteration):
                break  # the node exited (a signal from outside, a failure) while it was sampled
            samples.append(sample)
            s = sample
            print(f"  {s.wall_s / 60:6.2f} min  sim {s.sim_s:9.3f} s  RSS {s.rss_mb:7.1f} MB  "
                  f"anon {s.anon_mb:7.1f} MB  CPU {s.cpu_s:8.1f} s", flush=True)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        code = proc.wait(STOP_TIMEOUT_S)
        clock.close()
        log.close()
    print(f"node exit code {code}")
    _report(samples, a.settle_minutes * 60, a.split_s)
    good = code == 0 and (a.no_record or _check_all(_files(mcap), _check_mcap, a.check_files)) & \
        (a.no_view or _check_all(_files(rrd), _check_rrd, a.check_files))
    if a.out is None:
        shutil.rmtree(out, ignore_errors=True)
    else:
        print(f"files in {out}")
    return 0 if good else 1


if __name__ == "__main__":
    if sys.argv[1:2] == ["--node-probe"]:
        _node_with_probe(sys.argv[2:])
    sys.exit(main())
