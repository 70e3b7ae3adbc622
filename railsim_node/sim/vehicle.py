"""The 1/8-car vehicle of Tab. 1 as a vertical chain of masses, one chain per wheel.

Top to bottom: car body (m_bg4) -(k_bg34, C_bg4)- bogie (m_bg3) -(k_bg23, C_bg3)- wheelset
(m_bg2) -(k_bg12, C_bg2)- contact mass (m_bg1) -(Hertz contact)- rail. With contact_mass_kg = 0
the wheelset itself is in contact and k_bg12, C_bg2 drop out. Displacements are positive
downwards; gravity loads every mass.
"""

from __future__ import annotations

from .assembly import Triplets
from .params import VehicleParams


def chain_links(vehicle: VehicleParams) -> list[tuple[float, float]]:
    """(stiffness, damping) of the links between consecutive chain masses, top to bottom."""
    links = [(vehicle.secondary_stiffness_n_m, vehicle.secondary_damping_n_s_m),
             (vehicle.primary_stiffness_n_m, vehicle.primary_damping_n_s_m)]
    if vehicle.contact_mass_kg > 0:
        links.append((vehicle.wheel_stiffness_n_m, vehicle.wheel_damping_n_s_m))
    return links


def assemble_vehicle(vehicle: VehicleParams, dofs: list[int], gravity_m_s2: float,
                     mass: Triplets, damping: Triplets, stiffness: Triplets, load) -> None:
    """Add one chain at the given DOFs (top first); `load` is the global gravity vector."""
    for dof, m in zip(dofs, vehicle.masses_kg):
        mass.add_diagonal(dof, m)
        load[dof] += m * gravity_m_s2
    for (k, c), (a, b) in zip(chain_links(vehicle), zip(dofs[:-1], dofs[1:])):
        stiffness.add_link(a, b, k)
        damping.add_link(a, b, c)


def static_wheel_load_n(vehicle: VehicleParams, gravity_m_s2: float) -> float:
    return sum(vehicle.masses_kg) * gravity_m_s2
