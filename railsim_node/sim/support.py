"""Rail support: pads (spring + damper) at each sleeper, sleepers as masses, three soil masses in a
vertical chain under each sleeper, and shear coupling between neighbouring soil columns (Tab. 1).

Chain under sleeper j: rail -(k_pad, C_pad)- sleeper -(k_s01, C_s01)- soil 1 -(k_s12, C_s12)-
soil 2 -(k_s23, C_s23)- soil 3 -(k_s34, C_s34)- fixed ground. Shear coupling: soil layer i of
column j is linked to layer i of column j+1 by (k_sii, C_sii).
"""

from __future__ import annotations

from .assembly import Triplets
from .params import TrackParams


def assemble_support(track: TrackParams, rail_w_dof, sleeper_dof, soil_dof,
                     mass: Triplets, damping: Triplets, stiffness: Triplets) -> None:
    soil = track.soil
    n_sleepers = len(sleeper_dof)
    for j in range(n_sleepers):
        chain = [int(sleeper_dof[j])] + [int(d) for d in soil_dof[j]] + [-1]
        stiffness.add_link(int(rail_w_dof[j]), chain[0], track.pad.stiffness_n_m)
        damping.add_link(int(rail_w_dof[j]), chain[0], track.pad.damping_n_s_m)
        mass.add_diagonal(chain[0], track.sleeper_mass_kg)
        for layer in range(3):
            mass.add_diagonal(chain[layer + 1], soil.masses_kg[layer])
        for link in range(4):
            stiffness.add_link(chain[link], chain[link + 1], soil.stiffness_n_m[link])
            damping.add_link(chain[link], chain[link + 1], soil.damping_n_s_m[link])
        if soil.shear_coupling and j + 1 < n_sleepers:
            for layer in range(3):
                a, b = int(soil_dof[j][layer]), int(soil_dof[j + 1][layer])
                stiffness.add_link(a, b, soil.shear_stiffness_n_m[layer])
                damping.add_link(a, b, soil.shear_damping_n_s_m[layer])
