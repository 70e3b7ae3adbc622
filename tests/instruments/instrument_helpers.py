"""Short instrumented runs (dt 1e-5 s) for the instrument tests."""

from __future__ import annotations

import numpy as np

from railsim_node.instruments import instrumented_simulation, load_instruments
from railsim_node.sim import load_scenario

DT = ["solver.dt_s=1e-5"]
SPEED_M_S = 100.0 / 3.6
SLEEPER_M = 0.5435
MID_CRIB_4_M = 4.5 * SLEEPER_M  # the paper's first impact (x = 2.31 m) lies in crib 4


def run_instrumented(*overrides, duration_s: float, instrument_set=(), block_steps: int = 4000):
    """(sim, iset, {name: (time_s, values)} over the whole run)."""
    sc = load_scenario(None, [*DT, f"solver.duration_s={duration_s}", *overrides])
    sim, iset = instrumented_simulation(sc, load_instruments(None, instrument_set))
    total = int(round(duration_s / sim.dt_s))
    parts: dict[str, list] = {}
    while sim.steps < total:
        for name, r in iset.process(sim.step(min(block_steps, total - sim.steps))).items():
            parts.setdefault(name, []).append((r.time_s, r.values))
    signals = {n: (np.concatenate([t for t, _ in p]), np.concatenate([v for _, v in p])) for n, p in parts.items()}
    return sim, iset, signals
