"""What a whole train's passage costs (issue 13, item 4; run by hand, not a test).

    .venv/bin/python benchmarks/bench_train.py                  # 10 and 60 wagons, the issue's case
    .venv/bin/python benchmarks/bench_train.py --wagons 10      # one train length (or several)
    .venv/bin/python benchmarks/bench_train.py --quick          # 2 wagons, to try it out
    .venv/bin/python benchmarks/bench_train.py --memory         # peak memory at 10, 60, 150 wagons, coarse dt

The case: `railsim simulate --set train.layout=train --set train.wagons=N` with 10 flat wheels per
240 drawn by seed (`train.wheel_flats`, share 10/240, the default length distribution), 100 km/h,
the default instrument site (msgs_config/instruments.yaml), dt 1e-5, `--workers 2`, `--summary`
(no MCAP), run as a subprocess. Printed per train length:

- passage: simulated passage time (from the first wheel entering the site's influence to the
  last leaving it) over the wall time; target >= 1 (issue 13) on this 2-core machine;
- CPU per wheel: CPU seconds of the command and its workers (getrusage of the waited children)
  per wheel, and the ratio between the longest and the shortest train (target within 10 %);
- the groups' stepping time in the workers (the summary's group_wall_time_s, wall-clock: on a
  loaded machine more than its CPU time);
- the command's own CPU time (sampled with the memory), the rest being the workers';
- peak memory: the largest sum of the resident sizes of the command and its workers, sampled
  every 0.2 s (target < 2 GiB).

`--memory` runs 10, 60 and 150 wagons at dt 1e-4 with round wheels and 10 kHz instruments (a
passage's memory depends on the probe rate and the train's length, not on the physics' accuracy),
so that the 150-wagon upper bound of train.wagons takes minutes, not hours.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

REPO = Path(__file__).resolve().parents[1]
RAILSIM = Path(sys.executable).with_name("railsim")
FLAT_SHARE = 10 / 240


def case_args(wagons: int, dt_s: float, workers: int, flats: bool, rate_hz: float | None) -> list[str]:
    sets = ["train.layout=train", f"train.wagons={wagons}", f"solver.dt_s={dt_s:g}", "vehicle.speed_kmh=100"]
    sets.append(f"train.wheel_flats={{seed: 13, share_flat: {FLAT_SHARE!r}}}" if flats else "wheel.flats=[]")
    args = [str(RAILSIM), "simulate", "--instruments", str(REPO / "msgs_config" / "instruments.yaml"),
            "--workers", str(workers), "--progress", "off"]
    for s in sets:
        args += ["--set", s]
    if rate_hz:
        args += ["--instrument-set", f"defaults.rate_hz={rate_hz:g}"]
    return args


class PeakMemory:
    """The largest sum of resident set sizes of a process and its descendants, sampled; and the
    process's own CPU time at the last sample (what is not the workers')."""

    def __init__(self, pid: int, period_s: float = 0.2):
        self.peak_bytes = 0
        self.main_cpu_s = 0.0
        self._proc = psutil.Process(pid)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(period_s,), daemon=True)
        self._thread.start()

    def _run(self, period_s: float) -> None:
        while not self._stop.is_set():
            try:
                procs = [self._proc, *self._proc.children(recursive=True)]
                t = self._proc.cpu_times()
                self.main_cpu_s = t.user + t.system
                total = 0
                for p in procs:
                    try:
                        total += p.memory_info().rss
                    except psutil.Error:
                        pass
                self.peak_bytes = max(self.peak_bytes, total)
            except psutil.Error:
                return
            self._stop.wait(period_s)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def run_case(wagons: int, dt_s: float, workers: int, flats: bool, rate_hz: float | None = None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        summary_path = Path(tmp) / "s.json"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        proc = subprocess.Popen([*case_args(wagons, dt_s, workers, flats, rate_hz), "--summary", str(summary_path)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        memory = PeakMemory(proc.pid)
        out, err = proc.communicate()
        wall = time.perf_counter() - started
        memory.stop()
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            raise SystemExit(f"bench_train: {wagons} wagons failed (exit {proc.returncode}): {err.strip()[-2000:]}")
        s = json.loads(summary_path.read_text())
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    flat = sum(1 for w in s["truth"] if w["n_flats"])
    return {"wagons": wagons, "wheels": s["n_wheels"], "flat_wheels": flat, "groups": s["n_groups"],
            "passage_s": s["sim_time_s"], "wall_s": wall, "ratio": s["sim_time_s"] / wall, "cpu_s": cpu,
            "cpu_per_wheel_s": cpu / s["n_wheels"], "core_s": s["group_wall_time_s"], "main_cpu_s": memory.main_cpu_s,
            "steps_per_group": sum(g["steps"] for g in s["groups"]) / s["n_groups"],
            "peak_memory_mib": memory.peak_bytes / 2**20, "where": s["where"]}


def report(r: dict) -> None:
    print(f"{r['wagons']:4d} wagons ({r['wheels']} wheels, {r['flat_wheels']} flat, {r['groups']} groups of "
          f"{r['steps_per_group']:.0f} steps on {r['where']}):", flush=True)
    print(f"     passage {r['passage_s']:.2f} s simulated in {r['wall_s']:.1f} s wall: ratio {r['ratio']:.3f} "
          f"(target >= 1)")
    print(f"     CPU {r['cpu_s']:.1f} s = {r['cpu_per_wheel_s']:.2f} s per wheel = "
          f"{r['cpu_s'] / r['groups'] / r['steps_per_group'] * 1e6:.0f} us per group step (all of the run's CPU); "
          f"the groups' stepping took {r['core_s']:.1f} s of wall time in the workers")
    print(f"     of the CPU: {r['main_cpu_s']:.1f} s in the command's own process (planning, the instruments on the "
          f"summed probes, the detector, the outputs), the rest in the workers (start-up and the groups)")
    print(f"     peak memory {r['peak_memory_mib']:.0f} MiB (sum of processes; target < 2048)", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wagons", type=int, nargs="+", default=[10, 60])
    ap.add_argument("--quick", action="store_true", help="2 wagons only")
    ap.add_argument("--memory", action="store_true", help="peak memory at 10, 60, 150 wagons, dt 1e-4")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dt", type=float, default=1e-5)
    a = ap.parse_args()
    if a.memory:
        results = [run_case(n, 1e-4, a.workers, flats=False, rate_hz=10000.0) for n in (10, 60, 150)]
    else:
        wagons = [2] if a.quick else a.wagons
        results = [run_case(n, a.dt, a.workers, flats=True) for n in wagons]
    for r in results:
        report(r)
    if len(results) > 1:
        lo, hi = results[0], results[-1]
        print(f"CPU per wheel, {hi['wagons']} / {lo['wagons']} wagons: {hi['cpu_per_wheel_s'] / lo['cpu_per_wheel_s']:.3f} "
              f"(target within 10 %); peak memory {hi['peak_memory_mib'] / lo['peak_memory_mib']:.2f} x")
    print(json.dumps(results))


if __name__ == "__main__":
    main()
