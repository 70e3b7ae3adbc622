"""What a whole train's passage costs (issue 13, item 4; run by hand, not a test).

    .venv/bin/python benchmarks/bench_train.py                  # 10 and 60 wagons, the issue's case
    .venv/bin/python benchmarks/bench_train.py --wagons 10      # one train length (or several)
    .venv/bin/python benchmarks/bench_train.py --quick          # 2 wagons, to try it out
    .venv/bin/python benchmarks/bench_train.py --memory         # peak memory at 10, 60, 150 wagons, coarse dt
    .venv/bin/python benchmarks/bench_train.py --wagons 10 --estimate 60   # and 60 wagons' cost from 10's groups
    .venv/bin/python benchmarks/bench_train.py --profile        # where a flat group's step goes (in-process)
    .venv/bin/python benchmarks/bench_train.py --bound          # a lower bound on any decomposition's CPU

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
  every 0.2 s (target < 2 GiB);
- the groups by kind: "flat" (a simulated wheel has a flat: the impacts' influence length) and
  "round" (the static decay's), their count, steps and CPU (each group's own, in its worker).

`--estimate N` ESTIMATES (does not run) the N-wagon passage of the same case from the last
measured run: its plan (cheap) gives each group's kind and steps, each costs the measured CPU per
step of its kind, and the rest of the CPU (start-up, the command's own work) is scaled by the
passage's simulated time; the wall ratio on two idle cores is then passage / (CPU / 2).

`--profile` takes the 10-wagon case's first group whose core has a flat and times its first
steps (CPU of this process, best of `--rounds` interleaved rounds) as planned and with one thing
changed at a time: the force replay off (the probes read the whole track), the scenario's own
window instead of the one sized for the impacts' reach, the flats removed (a round group of the
same wagons), and both the window and the replay as a round group gets them; with the time to
build the simulation (factorisation, columns) and Newton's iterations a step.

`--bound` gives a LOWER BOUND on the CPU of any decomposition of this model for the 60-wagon case:
every wheel stepped only while it is within its own influence length of the site (55 m with a flat,
the static decay's without), each wheel-step at the marginal CPU of one more wheel in a step (the
slope over 1, 2 and 3 round wagons alone, with no context and no replay, in the window a flat group
gets), and nothing for the window, the context wagons or the replay; so the passage's ratio can be
at most passage / (bound / 2) on two cores with this model at this dt.

`--memory` runs 10, 60 and 150 wagons at dt 1e-4 with round wheels and 10 kHz instruments (a
passage's memory depends on the probe rate and the train's length, not on the physics' accuracy),
so that the 150-wagon upper bound of train.wagons takes minutes, not hours.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import resource
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import psutil

from railsim_node.instruments import load_instruments
from railsim_node.instruments.instrument_set import probes_for
from railsim_node.passage import plan_passage
from railsim_node.passage.plan import IMPACT_INFLUENCE_M, wheels_influence_length_m
from railsim_node.sim import Simulation, load_scenario
from railsim_node.sim.simulation import wheel_params

REPO = Path(__file__).resolve().parents[1]
RAILSIM = Path(sys.executable).with_name("railsim")
INSTRUMENTS = REPO / "msgs_config" / "instruments.yaml"
FLAT_SHARE = 10 / 240


def case_sets(wagons: int, dt_s: float, flats: bool) -> list[str]:
    sets = ["train.layout=train", f"train.wagons={wagons}", f"solver.dt_s={dt_s:g}", "vehicle.speed_kmh=100"]
    sets.append(f"train.wheel_flats={{seed: 13, share_flat: {FLAT_SHARE!r}}}" if flats else "wheel.flats=[]")
    return sets


def case_args(wagons: int, dt_s: float, workers: int, flats: bool, rate_hz: float | None) -> list[str]:
    args = [str(RAILSIM), "simulate", "--instruments", str(INSTRUMENTS), "--workers", str(workers), "--progress", "off"]
    for s in case_sets(wagons, dt_s, flats):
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
            "peak_memory_mib": memory.peak_bytes / 2**20, "where": s["where"], "kinds": group_kinds(s["groups"])}


def kind(influence_m: float) -> str:
    return "flat" if influence_m >= IMPACT_INFLUENCE_M else "round"


def group_kinds(groups: list[dict]) -> dict:
    """Per kind of group: how many, their steps and their CPU (each in the worker that ran it)."""
    out = {}
    for g in groups:
        k = out.setdefault(kind(g["influence_m"]), {"groups": 0, "steps": 0, "cpu_s": 0.0})
        k["groups"] += 1
        k["steps"] += g["steps"]
        k["cpu_s"] += g["cpu_time_s"]
    for k in out.values():
        k["cpu_us_per_step"] = 1e6 * k["cpu_s"] / k["steps"]
    return out


def estimate(measured: dict, wagons: int, dt_s: float) -> dict:
    """An ESTIMATE of the N-wagon passage's CPU from the measured run's per-step CPU by kind."""
    sc = load_scenario(None, case_sets(wagons, dt_s, flats=True))
    config = load_instruments(str(INSTRUMENTS))
    plan = plan_passage(sc, probes_for(config, sc), config.probe_every)
    kinds = {}
    for g in plan.groups:
        k = kinds.setdefault(kind(g.influence_m), {"groups": 0, "steps": 0})
        k["groups"] += 1
        k["steps"] += g.n_steps
    groups_cpu = sum(k["steps"] * measured["kinds"][name]["cpu_us_per_step"] * 1e-6 for name, k in kinds.items())
    rest = measured["cpu_s"] - sum(k["cpu_s"] for k in measured["kinds"].values())
    passage_s = plan.end_step * dt_s
    cpu = groups_cpu + rest * passage_s / measured["passage_s"]
    return {"wagons": wagons, "wheels": plan.n_wheels, "kinds": kinds, "passage_s": passage_s, "cpu_s": cpu,
            "cpu_per_wheel_s": cpu / plan.n_wheels, "ratio_two_idle_cores": passage_s / (cpu / 2)}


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
    print(f"     peak memory {r['peak_memory_mib']:.0f} MiB (sum of processes; target < 2048)")
    for name, k in sorted(r["kinds"].items()):
        print(f"     {name} groups: {k['groups']} x {k['steps'] / k['groups']:.0f} steps, CPU {k['cpu_s']:.1f} s "
              f"({k['cpu_s'] / k['groups']:.1f} s a group, {k['cpu_us_per_step']:.0f} us a step)", flush=True)


def report_estimate(e: dict) -> None:
    kinds = ", ".join(f"{k['groups']} {name} groups of {k['steps'] / k['groups']:.0f} steps"
                      for name, k in sorted(e["kinds"].items()))
    print(f"ESTIMATE (not run) {e['wagons']} wagons ({e['wheels']} wheels; {kinds}): passage {e['passage_s']:.2f} s, "
          f"CPU {e['cpu_s']:.0f} s = {e['cpu_per_wheel_s']:.2f} s per wheel; on two idle cores a ratio of about "
          f"{e['ratio_two_idle_cores']:.3f}", flush=True)


def profile_variants(wagons: int = 10, dt_s: float = 1e-5) -> tuple[object, dict]:
    """The first group with a flat in its core, and the variants of it to time."""
    sc = load_scenario(None, case_sets(wagons, dt_s, flats=True))
    config = load_instruments(str(INSTRUMENTS))
    probes = probes_for(config, sc)
    plan = plan_passage(sc, probes, config.probe_every)
    flat = {i for i, w in enumerate(wheel_params(sc)) if w.flats}
    g = next(g for g in plan.groups if flat & set(g.wheels))
    small = dataclasses.replace(g.scenario, track=dataclasses.replace(g.scenario.track,
                                                                      window_sleepers=sc.track.window_sleepers))
    round_sc = dataclasses.replace(g.scenario, train=dataclasses.replace(
        g.scenario.train, wheels=tuple(dataclasses.replace(w, flats=()) for w in g.scenario.train.wheels)))
    round_small = dataclasses.replace(round_sc, track=small.track)
    base = {"probes": probes, "probe_every": config.probe_every, "probe_wheels": g.probe_wheels,
            "window_phase_m": g.window_phase_m}
    variants = {"as planned (flat group)": (g.scenario, base),
                "replay off": (g.scenario, {**base, "probe_wheels": None}),
                f"window {sc.track.window_sleepers} sleepers": (small, base),
                "flats removed": (round_sc, base),
                f"flats removed, window {sc.track.window_sleepers}": (round_small, base)}
    return g, variants


def profile(steps: int, rounds: int) -> dict:
    warnings.simplefilter("ignore")  # AccuracyWarning at dt 1e-5
    g, variants = profile_variants()
    best: dict[str, dict] = {}
    for _ in range(rounds):
        for name, (scenario, kwargs) in variants.items():
            started = time.process_time()
            sim = Simulation(scenario, **kwargs)
            built = time.process_time()
            sim.step(steps)
            done = time.process_time()
            row = {"us_per_step": 1e6 * (done - built) / steps, "build_s": built - started, "dofs": sim.summary()["dofs"],
                   "newton_iterations_mean": sim.summary()["newton_iterations_mean"]}
            if name not in best or row["us_per_step"] < best[name]["us_per_step"]:
                best[name] = row
    print(f"group {g.index} (wheels {g.wheels[0]}-{g.wheels[-1]}, simulating {len(g.simulated_wheels)} wheels), "
          f"its first {steps} steps, best of {rounds}:")
    for name, row in best.items():
        print(f"  {name:32s} {row['us_per_step']:6.0f} us a step, {row['dofs']} DOFs, build {row['build_s']:.1f} s, "
              f"Newton {row['newton_iterations_mean']:.2f} a step", flush=True)
    return best


def _best_us_per_step(scenario, steps: int, rounds: int) -> float:
    best = math.inf
    for _ in range(rounds):
        sim = Simulation(scenario)
        started = time.process_time()
        sim.step(steps)
        best = min(best, 1e6 * (time.process_time() - started) / steps)
    return best


def bound(steps: int, rounds: int, wagons: int = 60, dt_s: float = 1e-5) -> dict:
    """A LOWER BOUND on the CPU of any decomposition of this model for the N-wagon case: every wheel
    stepped only while it is within its own influence length of the site (55 m with a flat, the
    static decay's without), at the marginal CPU of one more wheel in a step (the slope of 1, 2
    and 3 round wagons alone, no context, no replay, in the window a flat group gets), with no cost
    for the window, the context wagons or anything else."""
    warnings.simplefilter("ignore")  # AccuracyWarning at dt 1e-5
    config = load_instruments(str(INSTRUMENTS))
    sc = load_scenario(None, case_sets(wagons, dt_s, flats=True))
    plan = plan_passage(sc, probes_for(config, sc), config.probe_every)
    window = max(g.scenario.track.window_sleepers for g in plan.groups)
    n_wheels, us = [], []
    for n in (1, 2, 3):
        alone = load_scenario(None, [*case_sets(n, dt_s, flats=False), f"track.window_sleepers={window}"])
        n_wheels.append(4 * n)
        us.append(_best_us_per_step(alone, steps, rounds))
    slope_us, intercept_us = np.polyfit(n_wheels, us, 1)
    site_m = plan.site_m[1] - plan.site_m[0]
    own_m = [2.0 * wheels_influence_length_m(sc, [w]) + site_m for w in wheel_params(sc)]
    wheel_steps = sum(length / sc.vehicle.speed_m_s / dt_s for length in own_m)
    cpu = wheel_steps * slope_us * 1e-6
    passage_s = plan.end_step * dt_s
    print(f"CPU a step of round wagons alone (window {window}, no replay, best of {rounds} x {steps} steps): "
          + ", ".join(f"{n} wheels {u:.0f} us" for n, u in zip(n_wheels, us))
          + f"; {slope_us:.1f} us per wheel more, {intercept_us:.0f} us with none")
    print(f"LOWER BOUND {wagons} wagons: {wheel_steps / 1e6:.1f} M wheel-steps (each wheel within its own "
          f"influence length of the site) x {slope_us:.1f} us = {cpu:.0f} s of CPU; passage {passage_s:.2f} s: "
          f"ratio at most {passage_s / (cpu / 2):.2f} on two idle cores (target >= 1)", flush=True)
    return {"window_sleepers": window, "wheels": n_wheels, "us_per_step": us, "us_per_wheel": slope_us,
            "us_intercept": intercept_us, "wheel_steps": wheel_steps, "cpu_s": cpu, "passage_s": passage_s,
            "ratio_at_most": passage_s / (cpu / 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wagons", type=int, nargs="+", default=[10, 60])
    ap.add_argument("--quick", action="store_true", help="2 wagons only")
    ap.add_argument("--memory", action="store_true", help="peak memory at 10, 60, 150 wagons, dt 1e-4")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dt", type=float, default=1e-5)
    ap.add_argument("--profile", action="store_true", help="where a flat group's step goes (see above)")
    ap.add_argument("--bound", action="store_true", help="a lower bound on any decomposition's CPU (see above)")
    ap.add_argument("--steps", type=int, default=3000, help="--profile: steps timed per variant")
    ap.add_argument("--rounds", type=int, default=3, help="--profile: interleaved rounds")
    ap.add_argument("--estimate", type=int, nargs="*", default=[],
                    help="train lengths whose cost to estimate from the last measured run (not run)")
    a = ap.parse_args()
    if a.profile:
        print(json.dumps(profile(a.steps, a.rounds)))
        return
    if a.bound:
        print(json.dumps(bound(a.steps, a.rounds)))
        return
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
    estimates = [estimate(results[-1], n, a.dt) for n in a.estimate] if not a.memory else []
    for e in estimates:
        report_estimate(e)
    print(json.dumps({"measured": results, "estimated": estimates}))


if __name__ == "__main__":
    main()
