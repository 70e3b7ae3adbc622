"""solver.initial_state = rolling: a simulation starts in the equilibrium that rolls with its wheels
(simulation.ROLLING_SHIFT_M), not at rest, so a round wheel started here reads at a place 1 m ahead
what the same wheel started 2 m earlier reads when it gets here. At rest (static), the start sends
a transient through the track."""

from __future__ import annotations

import warnings

import numpy as np

from railsim_node.sim import load_scenario
from railsim_node.sim.accuracy import AccuracyWarning
from railsim_node.sim.probes import Probe
from railsim_node.sim.simulation import Simulation

LATER_STEPS = 7200  # 2.0 m at 100 km/h and dt 1e-5: the two starts differ by whole steps
COMPARED_STEPS = 3000
PROBE_X_M = 1.3  # 1 m ahead of the later start


def _probes(sleeper_spacing_m: float) -> tuple[Probe, ...]:
    sleeper = int(round(PROBE_X_M / sleeper_spacing_m))
    return (Probe("rail_acceleration", x_m=PROBE_X_M), Probe("sleeper_acceleration", sleeper=sleeper),
            Probe("pad_force", sleeper=sleeper), Probe("rail_shear_force", x_m=PROBE_X_M))


def _probe_values(initial_state: str, start_m: float, steps: int) -> np.ndarray:
    sc = load_scenario(None, ["wheel.flats=[]", "solver.dt_s=1e-5", "vehicle.speed_kmh=100",
                              f"vehicle.start_position_m={start_m}", f"solver.initial_state={initial_state}"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AccuracyWarning)
        sim = Simulation(sc, probes=_probes(sc.track.sleeper_spacing_m))
    return sim.step(steps).probe_values


def _start_differences(initial_state: str) -> np.ndarray:
    """Per probe, the largest difference between the later and the earlier start, as a fraction
    of the earlier start's peak."""
    later = _probe_values(initial_state, 0.3, COMPARED_STEPS)
    earlier = _probe_values(initial_state, 0.3 - 2.0, LATER_STEPS + COMPARED_STEPS)[LATER_STEPS:]
    return np.abs(later - earlier).max(axis=0) / np.abs(earlier).max(axis=0)


def test_a_round_wheel_starts_rolling_as_if_it_had_been_rolling():
    rail_acc, sleeper_acc, pad, shear = _start_differences("rolling")
    # Measured: 0.19, 0.042, 6e-4, 6e-4. What is left is the earlier run's own, smaller, start and
    # the second-order rest of the rolling equilibrium.
    assert rail_acc < 0.3 and sleeper_acc < 0.1
    assert pad < 2e-3 and shear < 2e-3


def test_a_start_at_rest_sends_a_transient():
    rail_acc, sleeper_acc, pad, shear = _start_differences("static")
    # Measured: 0.99, 3.15, 0.020, 0.013: what the rolling start removes.
    assert rail_acc > 0.5 and sleeper_acc > 1.0
    assert pad > 1e-2 and shear > 5e-3
