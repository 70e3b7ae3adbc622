"""Speed of the simulation core on the paper scenario (run by hand; prints ratios and rates).

    .venv/bin/python benchmarks/bench_core.py [--rounds 3]  # dt 1e-5 and 1e-6, error vs dt 1e-6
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

This machine's speed drifts by tens of percent within a second (a shared VM), so the direct loop
is run interleaved with the core: each core run is cut into 50 pieces and after every piece the
direct loop runs for about as long; the speed-up of a run is the direct loop's mean cost per step
over those pieces divided by the core's, both measured over the same stretch of time. --rounds
such runs per time step; the median and the range are printed. OpenBLAS is held to one thread:
the core runs on one core, and idle OpenBLAS threads spin on the others and bill their CPU time
to this process (SuperLU's solve in the direct loop calls BLAS).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads OpenBLAS

import argparse
import resource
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


class DirectLoop:
    """The naive loop the issue describes, on the full FE model (no reduction): one K and one C
    product and two sparse LU solves per step, nothing else (the cheapest such loop, so the
    speed-up over it is not flattered)."""

    def __init__(self) -> None:
        system = Simulation(load_scenario(None, ["track.reduction=none", "solver.dt_s=1e-5"])).system
        dt = 1e-5
        self.k, self.c = system.stiffness.tocsr(), system.damping.tocsr()
        self.lu = spla.splu((system.mass + 0.5 * dt * self.c + 0.25 * dt * dt * self.k).tocsc())
        self.u = np.zeros(self.k.shape[0])
        self.f = np.asarray(system.gravity_n, dtype=float)

    def run(self, n_steps: int) -> float:
        """CPU seconds for n_steps steps."""
        k, c, lu, u, f = self.k, self.c, self.lu, self.u, self.f
        cpu = time.process_time()
        for _ in range(n_steps):
            r = f - k @ u - c @ u
            u = lu.solve(r) + lu.solve(f)
        self.u = u
        return time.process_time() - cpu


def interleaved_run(overrides: list[str], direct: DirectLoop, pieces: int = 50) -> tuple[dict, float, float]:
    """One core run cut into `pieces`, each followed by about as much direct-loop time.
    Returns (summary, core CPU us per step, direct-loop CPU us per step over the same stretch)."""
    sim = Simulation(load_scenario(None, overrides))
    total = int(round(sim.scenario.solver.duration_s / sim.dt_s))
    chunk = max(1, total // pieces)
    core_s = direct_s = 0.0
    direct_steps = 0
    per_step_ratio = 20.0  # first guess of direct cost / core cost, refined as the run goes
    while sim.steps < total:
        n = min(chunk, total - sim.steps)
        cpu = time.process_time()
        sim.step(n)
        piece = time.process_time() - cpu
        core_s += piece
        k = max(1, int(round(n / per_step_ratio)))
        direct_s += direct.run(k)
        direct_steps += k
        per_step_ratio = (direct_s / direct_steps) / (core_s / sim.steps)
    return sim.summary(), core_s / total * 1e6, direct_s / direct_steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--long", type=float, default=0.0, help="also run this many simulated seconds (round wheel)")
    ap.add_argument("--duration", type=float, default=0.1)
    ap.add_argument("--rounds", type=int, default=3, help="interleaved runs per time step")
    args = ap.parse_args()
    timed_run(["solver.dt_s=1e-5", "solver.duration_s=0.001"])  # compile / load the kernel cache
    direct = DirectLoop()
    direct.run(200)
    summaries = {}
    for dt in ("1e-5", "1e-6"):
        rows = []
        for r in range(args.rounds):
            summary, core_us, direct_us = interleaved_run([f"solver.dt_s={dt}", f"solver.duration_s={args.duration}"],
                                                          direct)
            rows.append((direct_us / core_us, core_us, direct_us))
            print(f"  dt {dt} run {r + 1}: core {core_us:.1f} us/step, direct loop {direct_us:.0f} us/step over the "
                  f"same stretch: {direct_us / core_us:.1f}x", flush=True)
        summaries[dt] = summary
        speedup, core_us, direct_us = sorted(rows)[len(rows) // 2]  # the median run
        target = 1.0 if dt == "1e-5" else 0.1
        print(f"dt {dt}: {summary['steps']} steps, speed-up over the direct loop {speedup:.1f}x (median of "
              f"{args.rounds}; range {min(r[0] for r in rows):.1f}-{max(r[0] for r in rows):.1f}x; target 17x); "
              f"that run: core {core_us:.1f} us/step, direct loop {direct_us:.0f} us/step (issue's machine "
              f"{ISSUE_DIRECT_LOOP_US:.0f}), real-time factor {float(dt) / (core_us * 1e-6):.3f} here, "
              f"{float(dt) / (core_us * 1e-6) * direct_us / ISSUE_DIRECT_LOOP_US:.3f} scaled to the issue's "
              f"machine (target {target:g}); peak force {summary['peak_contact_force_n'] / 1e3:.2f} kN, "
              f"{summary['dofs']} DOFs", flush=True)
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
