"""Dynamic behaviour: determinism, steady rolling, flat impacts, the reduced model, options."""

import numpy as np
import pytest

from railsim_node.sim import Simulation
from railsim_node.sim.irregularity import RailShape, german_psd
from railsim_node.sim.params import Defect

from .helpers import quick_scenario, run_quick


@pytest.fixture(scope="module")
def flat_run():
    return run_quick()


def test_deterministic(flat_run):
    sim2, block2, _ = run_quick()
    _, block, _ = flat_run
    assert np.array_equal(block.contact_normal_force_n, block2.contact_normal_force_n)
    assert np.array_equal(block.fields.rail_deflection_m, block2.fields.rail_deflection_m)


def test_chunked_stepping_equals_one_run(flat_run):
    _, block, _ = flat_run
    sim = Simulation(quick_scenario())
    parts = [sim.step(n) for n in (7, 993, 1, 999)]
    joined = type(parts[0]).concatenate(parts)
    assert np.array_equal(joined.time_s, block.time_s)
    assert np.array_equal(joined.contact_normal_force_n, block.contact_normal_force_n)
    assert np.allclose(np.diff(joined.time_s), 1e-4)  # 10 kHz, every sample once


def test_flat_unloads_then_hits(flat_run):
    sim, block, summary = flat_run
    t, force = block.time_s, block.contact_normal_force_n[:, 0]
    first_loss = t[np.argmax(force == 0)]
    # The wheel starts to drop onto the flat when its leading edge reaches the rail (10 ms).
    assert 0.0100 <= first_loss <= 0.0110
    assert summary["peak_contact_force_n"] > 3 * summary["static_wheel_load_n"]
    assert summary["peak_contact_force_time_s"] > first_loss
    assert 0.5e-3 < summary["longest_contact_loss_s"] < 2.0e-3
    assert summary["peak_sleeper_acceleration_g"] > 10


def test_newton_takes_one_iteration_a_step_in_contact(flat_run):
    # Newton starts from the previous step's local forces; from the free response it took two.
    _, block, summary = flat_run
    assert summary["newton_iterations_mean"] <= 1.0
    assert summary["newton_iterations_max"] <= 2
    assert (block.newton_iterations[block.contact_normal_force_n[:, 0] > 0] == 1).mean() > 0.95


def test_round_wheel_rolls_at_static_load():
    sim, block, summary = run_quick("wheel.flats=[]", "solver.duration_s=0.06")  # about 3 window shifts
    force = block.contact_normal_force_n[:, 0]
    assert summary["longest_contact_loss_s"] == 0.0
    assert summary["mean_contact_force_n"] == pytest.approx(summary["static_wheel_load_n"], rel=0.01)
    assert np.abs(force / summary["static_wheel_load_n"] - 1).max() < 0.05
    assert np.ptp(block.wheel_position_m[:, 0]) == pytest.approx(100 / 3.6 * (0.06 - 1e-4), rel=1e-9)


def test_reduced_model_matches_full_model(flat_run):
    _, block, summary = flat_run
    _, full, full_summary = run_quick("track.reduction=none")
    assert summary["peak_contact_force_n"] == pytest.approx(full_summary["peak_contact_force_n"], rel=1e-3)
    f, g = block.contact_normal_force_n[:, 0], full.contact_normal_force_n[:, 0]
    assert np.abs(f - g).max() < 0.005 * g.max()
    a, b = block.sleeper_acceleration_m_s2[:, 0], full.sleeper_acceleration_m_s2[:, 0]
    assert np.abs(a - b).max() < 0.01 * np.abs(b).max()
    assert np.allclose(block.fields.rail_deflection_m, full.fields.rail_deflection_m, atol=2e-6)


def test_hanging_sleeper_softens_the_track():
    _, _, base = run_quick("wheel.flats=[]", "solver.duration_s=0.001")
    _, _, hung = run_quick("wheel.flats=[]", "solver.duration_s=0.001", "track.gap_sleepers=[{sleeper: 0, gap_m: 0.002}]")
    _, _, closed = run_quick("wheel.flats=[]", "solver.duration_s=0.001", "track.gap_sleepers=[{sleeper: 0, gap_m: 0.0}]")
    assert hung["static_rail_deflection_m"] > 1.3 * base["static_rail_deflection_m"]
    assert closed["static_rail_deflection_m"] == pytest.approx(base["static_rail_deflection_m"], rel=1e-9)


@pytest.mark.parametrize("override, direction", [
    ("rail.axial_force_n=-1.0e6", +1), ("rail.axial_force_n=1.0e6", -1),
    ("rail.beam_theory=timoshenko", +1), ("track.soil.shear_coupling=false", +1),
])
def test_options_move_the_static_deflection(override, direction):
    _, _, base = run_quick("wheel.flats=[]", "solver.duration_s=0.0001")
    _, _, other = run_quick("wheel.flats=[]", "solver.duration_s=0.0001", override)
    change = other["static_rail_deflection_m"] / base["static_rail_deflection_m"] - 1
    assert direction * change > 1e-4


def test_dip_raises_the_force():
    _, _, base = run_quick("wheel.flats=[]", "solver.duration_s=0.03")
    _, _, dip = run_quick("wheel.flats=[]", "solver.duration_s=0.03",
                          "track.irregularities=[{type: dip, position_m: 0.4, length_m: 0.2, depth_m: 0.001}]")
    assert dip["peak_contact_force_n"] > 1.1 * base["peak_contact_force_n"]


def test_initial_shape_needs_axial_force_to_load_the_rail():
    shape = "rail.initial_shape=[{type: bump, position_m: 0.0, length_m: 1.0, depth_m: 0.001}]"
    _, _, straight = run_quick("wheel.flats=[]", "solver.duration_s=0.0001")
    _, _, geom = run_quick("wheel.flats=[]", "solver.duration_s=0.0001", shape)
    _, _, compressed = run_quick("wheel.flats=[]", "solver.duration_s=0.0001", "rail.axial_force_n=-1.0e6")
    _, _, loaded = run_quick("wheel.flats=[]", "solver.duration_s=0.0001", shape, "rail.axial_force_n=-1.0e6")
    # Without axial force the shape is geometry only: the wheel meets the rail top earlier, but
    # the elastic deflection under it is unchanged.
    assert geom["static_rail_deflection_m"] == pytest.approx(straight["static_rail_deflection_m"], rel=1e-3)
    # Under compression a rail bent upwards is pushed further up: less deflection under the wheel.
    assert loaded["static_rail_deflection_m"] < compressed["static_rail_deflection_m"] - 1e-6


def test_random_roughness_is_seeded_and_has_the_spectrum_rms():
    d = Defect(type="random", position_m=0.0, length_m=200.0, seed=3, min_wavelength_m=0.5, max_wavelength_m=20.0)
    x = np.arange(0, 200, 0.01)
    z1, z2 = RailShape((d,)).height_m(x), RailShape((d,)).height_m(x)
    assert np.array_equal(z1, z2)
    w = np.linspace(2 * np.pi / 20, 2 * np.pi / 0.5, 20000)
    expected_rms = np.sqrt(np.trapezoid(german_psd(w, "german_low"), w))
    assert np.std(z1) == pytest.approx(expected_rms, rel=0.25)
    other = RailShape((Defect(**{**d.__dict__, "seed": 4}),)).height_m(x)
    assert not np.allclose(z1, other)


def test_summary_keys(flat_run):
    _, _, summary = flat_run
    for key in ("static_wheel_load_n", "mean_contact_force_n", "peak_contact_force_n", "peak_contact_force_time_s",
                "longest_contact_loss_s", "peak_sleeper_acceleration_g", "static_rail_deflection_m",
                "peak_rail_deflection_m", "sim_time_s", "wall_time_s", "steps", "real_time_factor"):
        assert key in summary
    assert summary["steps"] == 2000 and summary["sim_time_s"] == pytest.approx(0.02)


def test_reset_returns_to_static_state(flat_run):
    sim = Simulation(quick_scenario())
    first = sim.step(300)
    sim.reset()
    again = sim.step(300)
    assert sim.time_s == pytest.approx(0.003)
    assert np.array_equal(first.contact_normal_force_n, again.contact_normal_force_n)


def test_step_rejects_bad_counts():
    sim = Simulation(quick_scenario())
    with pytest.raises(ValueError, match="n_steps"):
        sim.step(-1)


@pytest.mark.parametrize("end_layer_bays, limit_m_s2, quiet", [(3, 30.0, True), (0, 100.0, False)])
def test_window_shifts_do_not_shake_the_rail(end_layer_bays, limit_m_s2, quiet):
    """A round wheel rolling over five window shifts: the rail under it stays quiet with the
    damped end layers; without them each shift's disturbance reaches the wheel (the reason the
    layers exist, docs/validation.md section 6)."""
    sim = Simulation(quick_scenario("wheel.flats=[]", "solver.duration_s=0.1", "output.rate_hz=1e5",
                                    f"track.end_layer_bays={end_layer_bays}"))
    block = sim.run()
    rolling = block.time_s > 0.02
    peak = np.abs(block.rail_acceleration_m_s2[rolling, 0]).max()
    assert (peak < limit_m_s2) == quiet, peak
