"""Speed of the simulation core on the paper scenario (run by hand; prints ratios and rates).

    .venv/bin/python benchmarks/bench_core.py            # dt 1e-5 and 1e-6, error vs dt 1e-6
    .venv/bin/python benchmarks/bench_core.py --long 10  # also 10 simulated seconds: cost and memory per second

Targets (issue 2): real-time factor >= 1 at dt = 1e-5 with the peak force within 1 % of the
dt = 1e-6 run, >= 0.1 at dt = 1e-6, on one core; cost per simulated second flat in run length.
Times are CPU seconds of this process (time.process_time), so other load on the machine disturbs
them less than wall time; compile time is excluded by a warm-up run.

The issue states its targets on a machine where the direct loop (two scipy sparse LU solves and
the K, C products per step on the full ~1,000-DOF model) costs 170 us per step. Machines differ
(and shared ones are loaded), so the same direct loop is measured here, in this process, and the
core's cost is also given as a speed-up over it and as the real-time factor it implies on the
issue's machine (170 us / direct-loop cost here, times the factor measured here). The targets
become: speed-up >= 17 over the direct loop (10 us per step there) at dt 1e-5 and at 1e-6.

This machine's speed drifts by tens of percent over seconds (a shared VM), so the direct loop and
the two core runs are measured in alternation for --rounds rounds; each figure is the least
disturbed (fastest) round, the speed-up is fastest over fastest, and the spread of the per-round
speed-ups is printed beside it. OpenBLAS is held to one thread: the core runs on one core, and idle
OpenBLAS threads spin on the others and bill their CPU time to this process.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads OpenBLAS

import argparse
import resource
import statistics
import time

import numpy as np
import scipy.sparse.linalg as spla

from railsim_node.sim import Simulation, load_scenario

ISSUE_DIRECT_LOOP_US = 170.0  # the issue's figure for the direct loop on its machine


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def timed_run(overrides: list[str]) -> tuple[dict, float]:
    sim = Simulation(load_scenario(None, overrides))
    cpu = time.process_time()
    total = int(round(sim.scenario.solver.duration_s / sim.dt_s))
    while sim.steps < total:
        sim.step(min(20000, total - sim.steps))  # blocks dropped as a streaming user would
    return sim.summary(), time.process_time() - cpu


def direct_loop_us_per_step(n_steps: int = 3000, repeats: int = 3) -> float:
    """CPU us per step of the naive loop the issue describes, on the full FE model (no reduction):
    one K and one C product and two sparse LU solves per step, nothing else (the cheapest such
    loop, so the speed-up below is not flattered). Best of `repeats`."""
    system = Simulation(load_scenario(None, ["track.reduction=none", "solver.dt_s=1e-5"])).system
    dt = 1e-5
    k, c = system.stiffness.tocsr(), system.damping.tocsr()
    lu = spla.splu((system.mass + 0.5 * dt * c + 0.25 * dt * dt * k).tocsc())
    u = np.zeros(k.shape[0])
    f = np.asarray(system.gravity_n, dtype=float)
    best = float("inf")
    for _ in range(repeats):
        cpu = time.process_time()
        for _ in range(n_steps):
            r = f - k @ u - c @ u
            u = lu.solve(r) + lu.solve(f)
        best = min(best, (time.process_time() - cpu) / n_steps * 1e6)
    return best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--long", type=float, default=0.0, help="also run this many simulated seconds (round wheel)")
    ap.add_argument("--duration", type=float, default=0.1)
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds of direct loop and core runs")
    args = ap.parse_args()
    timed_run(["solver.dt_s=1e-5", "solver.duration_s=0.001"])  # compile / load the kernel cache
    dts = ("1e-5", "1e-6")
    direct, core, summaries = [], {dt: [] for dt in dts}, {}
    for r in range(args.rounds):
        direct.append(direct_loop_us_per_step(n_steps=2000, repeats=1))
        for dt in dts:
            summary, cpu = timed_run([f"solver.dt_s={dt}", f"solver.duration_s={args.duration}"])
            summaries[dt] = summary
            core[dt].append(cpu / summary["steps"] * 1e6)
        print(f"round {r + 1}: direct loop {direct[-1]:.0f} us/step, core "
              + ", ".join(f"dt {dt} {core[dt][-1]:.1f} us/step" for dt in dts), flush=True)
    direct_us = min(direct)
    print(f"direct loop (2 sparse LU solves + K, C products per step, full FE): {direct_us:.1f} us/step here, "
          f"fastest of {args.rounds} (issue's machine: {ISSUE_DIRECT_LOOP_US:.0f}); machine factor "
          f"{direct_us / ISSUE_DIRECT_LOOP_US:.2f}", flush=True)
    for dt in dts:
        summary, us = summaries[dt], min(core[dt])
        rtf = float(dt) / (us * 1e-6)
        ratios = [d / c for d, c in zip(direct, core[dt])]
        print(f"dt {dt}: {summary['steps']} steps, {us:.1f} us/step (fastest round), real-time factor {rtf:.3f} here, "
              f"{rtf * direct_us / ISSUE_DIRECT_LOOP_US:.3f} scaled to the issue's machine (target "
              f"{1.0 if dt == '1e-5' else 0.1:g}); speed-up over the direct loop {direct_us / us:.1f}x (target 17x; "
              f"per round {min(ratios):.1f}-{max(ratios):.1f}x, median {statistics.median(ratios):.1f}x); "
              f"peak force {summary['peak_contact_force_n'] / 1e3:.2f} kN, {summary['dofs']} DOFs", flush=True)
    ref = summaries["1e-6"]["peak_contact_force_n"]
    print(f"peak force at dt 1e-5 vs 1e-6: {100 * (summaries['1e-5']['peak_contact_force_n'] / ref - 1):+.2f} % (target 1 %)")
    full, cpu_full = timed_run(["solver.dt_s=1e-5", f"solver.duration_s={args.duration}", "track.reduction=none"])
    print(f"full FE (no reduction), dt 1e-5: {cpu_full / full['steps'] * 1e6:.1f} us/step, {full['dofs']} DOFs, "
          f"peak {full['peak_contact_force_n'] / 1e3:.2f} kN "
          f"({100 * (summaries['1e-5']['peak_contact_force_n'] / full['peak_contact_force_n'] - 1):+.3f} % reduced vs full)")
    if args.long > 0:
        sim = Simulation(load_scenario(None, ["solver.dt_s=1e-5", "wheel.flats=[]", f"solver.duration_s={args.long}"]))
        steps_per_second = int(round(1.0 / sim.dt_s))
        print(f"long run, round wheel, dt 1e-5: {args.long:g} s")
        start_rss = rss_mb()
        for second in range(int(args.long)):
            cpu = time.process_time()
            for _ in range(steps_per_second // 20000):
                sim.step(20000)
            print(f"  second {second + 1}: {time.process_time() - cpu:.2f} CPU s, RSS {rss_mb():.0f} MB "
                  f"(start {start_rss:.0f} MB), window at x = {sim.state.window_origin_m:.1f} m", flush=True)


if __name__ == "__main__":
    main()
