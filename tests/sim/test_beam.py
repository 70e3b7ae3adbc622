"""The beam elements against closed-form beam theory."""

import numpy as np
import pytest
import scipy.linalg as sla

from railsim_node.sim.params import RailParams
from railsim_node.sim.rail import BeamElement, shape_functions
from railsim_node.sim.track import bay_matrices

RAIL = RailParams()
EI = RAIL.youngs_modulus_pa * RAIL.second_moment_m4


def cantilever_tip(rail: RailParams, length: float, elements: int, load: float) -> float:
    el = BeamElement.from_params(rail, length / elements)
    k, _ = bay_matrices(el.stiffness, el.mass, elements)
    free = np.arange(2, k.shape[0])
    f = np.zeros(k.shape[0])
    f[-2] = load
    u = np.linalg.solve(k[np.ix_(free, free)], f[free])
    return u[-2]


def test_euler_bernoulli_cantilever_is_exact():
    tip = cantilever_tip(RAIL, 2.0, 4, 1e4)
    assert tip == pytest.approx(1e4 * 2.0**3 / (3 * EI), rel=1e-10)


def test_timoshenko_cantilever_adds_shear_deflection():
    rail = RailParams(beam_theory="timoshenko")
    g = rail.youngs_modulus_pa / (2 * (1 + rail.poisson_ratio))
    length = 0.3  # deep: shear matters
    expected = 1e4 * length**3 / (3 * EI) + 1e4 * length / (rail.shear_coefficient * g * rail.area_m2)
    assert cantilever_tip(rail, length, 3, 1e4) == pytest.approx(expected, rel=1e-10)


def test_simply_supported_frequencies_converge_to_theory():
    length, n_el = 3.0, 30
    el = BeamElement.from_params(RAIL, length / n_el)
    k, m = bay_matrices(el.stiffness, el.mass, n_el)
    keep = [i for i in range(k.shape[0]) if i not in (0, k.shape[0] - 2)]  # w = 0 at both ends
    vals = sla.eigh(k[np.ix_(keep, keep)], m[np.ix_(keep, keep)], eigvals_only=True, subset_by_index=[0, 2])
    mass_per_length = RAIL.density_kg_m3 * RAIL.area_m2
    for n, omega2 in enumerate(vals, start=1):
        theory = (n * np.pi / length) ** 2 * np.sqrt(EI / mass_per_length)
        assert np.sqrt(omega2) == pytest.approx(theory, rel=1e-4)


def test_axial_tension_stiffens_and_compression_softens():
    tips = [cantilever_tip(RailParams(axial_force_n=f), 2.0, 8, 1e4) for f in (-5e5, 0.0, 5e5)]
    assert tips[0] > tips[1] > tips[2]


@pytest.mark.parametrize("phi", [0.0, 3.0])
def test_shape_functions_interpolate_nodes(phi):
    n0, n1 = shape_functions(0.0, 0.05, phi), shape_functions(1.0, 0.05, phi)
    assert np.allclose(n0, [1, 0, 0, 0]) and np.allclose(n1, [0, 0, 1, 0])
    xi = np.linspace(0, 1, 7)
    assert np.allclose([shape_functions(x, 0.05, phi)[[0, 2]].sum() for x in xi], 1.0)  # rigid translation
