"""Simulation(probe_wheels=...): the probes read the track's response to some wheels' contact
forces only (a linear track state stepped alongside, kernel_types.Replay). The track is linear, so
the responses to complementary sets of wheels add up to the whole track's, and the response to
every wheel is the whole track's (the vehicle loads the track only through the contacts)."""

import numpy as np
import pytest

from railsim_node.sim import ParameterError, Simulation
from railsim_node.sim.probes import Probe

from .helpers import quick_scenario

FLAT = "{length_m: 0.06, angle_deg: 0.0, shape: sharp, depth_m: 0.0}"
# A wagon whose wheel 1 hits at 10 ms near world sleeper 2 (the probes), with a window shift on the way.
WAGON = ("train.layout=wagon", "wheel.flats=[]", "vehicle.start_position_m=2.0",
         f"train.wheels=[{{index: 1, flats: [{FLAT}], first_flat_contact_time_s: 0.01}}]")
PROBES = (Probe("rail_shear_force", x_m=0.05), Probe("rail_acceleration", x_m=0.3), Probe("pad_force", sleeper=1),
          Probe("sleeper_acceleration", sleeper=0), Probe("rail_deflection", x_m=-1.0))
STEPS = 2000


def run(probe_wheels):
    sim = Simulation(quick_scenario(*WAGON), probes=PROBES, probe_wheels=probe_wheels)
    return sim, sim.step(STEPS)


@pytest.fixture(scope="module")
def runs():
    return {wheels: run(wheels) for wheels in (None, (0, 1, 2, 3), (1,), (0, 2, 3))}


def test_every_wheel_gives_the_whole_track_and_the_same_contacts(runs):
    whole, every = runs[None][1], runs[(0, 1, 2, 3)][1]
    peak = np.abs(whole.probe_values).max(axis=0)
    assert whole.probe_values.shape == (STEPS, len(PROBES)) and (peak > 0).all()
    assert np.abs(every.probe_values - whole.probe_values).max(axis=0) / peak == pytest.approx(0, abs=1e-9)
    assert np.array_equal(every.contact_normal_force_n, whole.contact_normal_force_n)  # the core is untouched
    assert every.contact_normal_force_n[:, 1].max() > 1.5 * every.contact_normal_force_n[0, 1]  # it hit


def test_complementary_wheels_add_up_to_the_whole_track(runs):
    whole, one, others = runs[None][1], runs[(1,)][1], runs[(0, 2, 3)][1]
    peak = np.abs(whole.probe_values).max(axis=0)
    assert np.abs(one.probe_values + others.probe_values - whole.probe_values).max(axis=0) / peak == \
        pytest.approx(0, abs=1e-9)
    # Neither part is the whole: each holds only its own wheels' share.
    assert (np.abs(one.probe_values - whole.probe_values).max(axis=0) / peak > 0.05).any()
    assert (np.abs(others.probe_values - whole.probe_values).max(axis=0) / peak > 0.05).any()


def test_the_replay_state_follows_the_window(runs):
    sim = runs[(1,)][0]
    assert sim.state.window_origin_m > sim._initial_state.window_origin_m  # the window moved on the way
    sim.reset()
    again = sim.step(STEPS)
    assert np.array_equal(again.probe_values, runs[(1,)][1].probe_values)


@pytest.mark.parametrize("wheels, key", [((), "probe_wheels"), ((0, 0), "probe_wheels"), ((4,), "probe_wheels"),
                                         ((-1,), "probe_wheels")])
def test_bad_probe_wheels_are_refused(wheels, key):
    with pytest.raises(ParameterError, match=key):
        Simulation(quick_scenario(*WAGON), probes=PROBES, probe_wheels=wheels)


def test_a_nonlinear_track_is_refused():
    with pytest.raises(ParameterError, match="track.gap_sleepers"):
        Simulation(quick_scenario(*WAGON, "track.gap_sleepers=[{sleeper: 3, gap_m: 0.001}]"), probes=PROBES,
                   probe_wheels=(1,))
