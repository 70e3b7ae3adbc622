"""R(phi) as a truncated Fourier series with flats."""

import numpy as np
import pytest

from railsim_node.sim.params import Flat, WheelParams
from railsim_node.sim.wheel import (WheelProfile, chord_flat_depth_m, exact_radius_m,
                                    initial_rotation_rad)


def test_chord_flat_depth():
    depth = chord_flat_depth_m(0.495, 0.1)
    assert depth == pytest.approx(0.495 - np.sqrt(0.495**2 - 0.05**2))
    assert depth == pytest.approx(0.1**2 / (8 * 0.495), rel=0.01)  # about L^2 / (8 R)
    profile = exact_radius_m(np.array([0.0]), WheelParams())
    assert 0.495 - profile[0] == pytest.approx(depth, rel=1e-12)


def test_round_wheel_is_a_constant():
    p = WheelProfile.from_params(WheelParams(flats=()))
    assert np.abs(p.table_m).max() < 1e-12


@pytest.mark.parametrize("shape", ["sharp", "rounded"])
def test_series_converges_to_the_cut_geometry(shape):
    params = WheelParams(flats=(Flat(length_m=0.1, shape=shape),))
    phi = np.linspace(-np.pi, np.pi, 20001)
    exact = exact_radius_m(phi, params)
    errors = []
    for n in (64, 256, 1024):
        p = WheelProfile.from_params(WheelParams(flats=params.flats, harmonics=n))
        errors.append(np.sqrt(np.mean((p.table_radius_at(phi) - exact) ** 2)))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < (2e-6 if shape == "sharp" else 1e-8)


def test_table_matches_the_series():
    p = WheelProfile.from_params(WheelParams(harmonics=128))
    phi = np.linspace(0, 2 * np.pi, 777)
    assert np.abs(p.table_radius_at(phi) - p.radius_at(phi)).max() < 5e-9  # linear interpolation: nanometres


def test_table_at_a_tiny_negative_angle():
    p = WheelProfile.from_params(WheelParams(harmonics=128))
    assert p.table_radius_at(np.array([-1e-18]))[0] == pytest.approx(p.radius_at(np.array([0.0]))[0], abs=5e-9)


def test_several_flats_at_their_angles():
    params = WheelParams(flats=(Flat(length_m=0.05, angle_deg=0.0), Flat(length_m=0.08, angle_deg=180.0)))
    p = WheelProfile.from_params(params)
    r = p.table_radius_at(np.array([0.0, np.pi, np.pi / 2]))
    assert 0.495 - r[0] == pytest.approx(chord_flat_depth_m(0.495, 0.05), rel=0.02)
    assert 0.495 - r[1] == pytest.approx(chord_flat_depth_m(0.495, 0.08), rel=0.02)
    assert abs(r[2] - 0.495) < 1e-5


def test_initial_rotation_places_the_leading_edge():
    params = WheelParams()
    speed = 100 / 3.6
    theta0 = initial_rotation_rad(params, speed)
    theta_at_contact = theta0 + speed / params.radius_m * params.first_flat_contact_time_s
    half = np.arcsin(0.1 / (2 * 0.495))
    assert theta_at_contact == pytest.approx(-half)  # leading edge (flat centre at 0) at the bottom
