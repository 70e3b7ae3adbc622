"""Convergence of the impact in dt, contact sections, Fourier harmonics and elements per bay.

Each study refines one parameter of the quick flat-wheel case and asserts that the peak contact
force settles: successive changes shrink, and the last one is small."""

import pytest

from .helpers import run_quick


def peaks(key, values):
    return [run_quick(f"{key}={v}")[2]["peak_contact_force_n"] for v in values]


def assert_settles(series, last_rel):
    changes = [abs(b - a) for a, b in zip(series, series[1:])]
    assert all(later < earlier for earlier, later in zip(changes, changes[1:])), (series, changes)
    assert changes[-1] < last_rel * series[-1], (series, changes)


def test_time_step():
    forces = peaks("solver.dt_s", ["2e-5", "1e-5", "5e-6", "2.5e-6"])
    assert_settles(forces, 0.005)
    # First order in dt (penetration rate by backward difference): extrapolate to dt -> 0.
    limit = 2 * forces[-1] - forces[-2]
    assert forces[1] == pytest.approx(limit, rel=0.01)  # dt = 1e-5 within 1 % of the limit


def test_contact_sections():
    assert_settles(peaks("contact.section_length_m", ["4e-3", "2e-3", "1e-3", "5e-4"]), 5e-4)


def test_fourier_harmonics():
    # Below ~256 harmonics Gibbs ringing at the flat edges dominates and the change is erratic.
    assert_settles(peaks("wheel.harmonics", [256, 512, 1024, 2048]), 1e-4)


def test_elements_per_bay():
    assert_settles(peaks("track.elements_per_bay", [3, 5, 10, 20]), 1e-4)
