"""Probes: shear-force bridges, deflection, pad force against statics."""

import numpy as np
import pytest

from railsim_node.sim import ParameterError, Simulation
from railsim_node.sim.probes import Probe

from .helpers import quick_scenario


@pytest.fixture(scope="module")
def crib_sim():
    # Wheel in the middle of the crib between world sleepers 0 (x = 0) and 1 (x = 0.5435).
    sc = quick_scenario("wheel.flats=[]", "vehicle.start_position_m=0.27175")
    probes = (Probe("rail_shear_force", x_m=0.05), Probe("rail_shear_force", x_m=0.4935),
              Probe("rail_deflection", x_m=0.27175), Probe("pad_force", sleeper=0), Probe("pad_force", sleeper=1),
              Probe("rail_shear_force", x_m=6.0), Probe("sleeper_displacement", sleeper=0),
              Probe("soil_acceleration", sleeper=0, layer=3), Probe("rail_bending_moment", x_m=0.27175))
    sim = Simulation(sc, probes=probes)
    return sim, sim.step(20)


def test_shear_bridge_difference_is_the_wheel_load(crib_sim):
    sim, block = crib_sim
    first = block.probe_values[0]
    assert first[0] - first[1] == pytest.approx(sim.static_wheel_load_n[0], rel=1e-3)


def test_pads_and_far_rail(crib_sim):
    sim, block = crib_sim
    first = block.probe_values[0]
    assert first[2] == pytest.approx(sim.static_rail_deflection_m[0], rel=1e-3)
    assert first[3] == pytest.approx(first[4], rel=1e-2)  # symmetric: both pads carry the same
    assert 0.2 * sim.static_wheel_load_n[0] < first[3] < 0.5 * sim.static_wheel_load_n[0]
    assert abs(first[5]) < 2e-3 * sim.static_wheel_load_n[0]  # 6 m away: the bowl has decayed
    assert first[6] > 0 and first[8] > 0  # sleeper pushed down; sagging moment under the wheel


def test_sampled_every_step(crib_sim):
    _, block = crib_sim
    assert block.probe_values.shape == (20, 9)
    assert np.allclose(np.diff(block.probe_time_s), 1e-5)


def test_probe_every_and_bad_kind():
    sim = Simulation(quick_scenario("wheel.flats=[]"), probes=(Probe("rail_deflection", x_m=0.0),), probe_every=5)
    assert sim.step(20).probe_values.shape == (4, 1)
    with pytest.raises(ParameterError, match="probe kind"):
        Probe("rail_twist")
