"""The linear part of the wheel-track system in a window of track that moves with the vehicle.

The window holds `window_sleepers` sleepers with the rail from the first to the last; the rail has
`elements_per_bay` elements per sleeper bay. Its mass, damping and stiffness matrices are the same
whatever world position the window is at (the track is periodic per bay; local deviations such as
hanging sleepers are nonlinear forces, not matrix changes). So when the leading wheel has moved one
bay, the state shifts back by one bay (`shift_map`), a bay of undisturbed track enters at the front
and one leaves at the rear, and the factorised system stays valid: runs of any length at flat
memory. Displacements are measured from the track's own static state (its self-weight is not
modelled); vehicle chains are appended after the track DOFs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .assembly import Triplets
from .params import RailParams, TrackParams, VehicleParams
from .rail import BeamElement, geometric_stiffness
from .support import assemble_support
from .vehicle import assemble_vehicle


@dataclass(frozen=True)
class DofMap:
    rail_w: np.ndarray  # per rail node
    rail_theta: np.ndarray
    sleeper: np.ndarray  # per sleeper
    soil: np.ndarray  # (sleepers, 3)
    vehicle: list[list[int]]  # per wheel: chain DOFs top to bottom (last one is in contact)
    n_track: int
    n_total: int

    @property
    def contact(self) -> np.ndarray:
        return np.array([chain[-1] for chain in self.vehicle], dtype=np.int64)


def number_dofs(track: TrackParams, n_chain: list[int]) -> DofMap:
    """Number DOFs bay by bay (rail nodes of the bay, then its sleeper and soil column)."""
    e, n_sl = track.elements_per_bay, track.window_sleepers
    n_nodes = (n_sl - 1) * e + 1
    rail_w = np.empty(n_nodes, dtype=np.int64)
    rail_t = np.empty(n_nodes, dtype=np.int64)
    sleeper = np.empty(n_sl, dtype=np.int64)
    soil = np.empty((n_sl, 3), dtype=np.int64)
    nxt = 0
    for j in range(n_sl):
        for node in range(j * e, min((j + 1) * e, n_nodes)):
            rail_w[node], rail_t[node] = nxt, nxt + 1
            nxt += 2
        sleeper[j] = nxt
        soil[j] = (nxt + 1, nxt + 2, nxt + 3)
        nxt += 4
    vehicle = []
    for n in n_chain:
        vehicle.append(list(range(nxt, nxt + n)))
        nxt += n
    return DofMap(rail_w, rail_t, sleeper, soil, vehicle, n_track=nxt - sum(n_chain), n_total=nxt)


@dataclass(frozen=True)
class LinearSystem:
    dofs: DofMap
    element: BeamElement
    mass: sp.csr_matrix
    damping: sp.csr_matrix
    stiffness: sp.csr_matrix
    geometric: sp.csr_matrix  # K_G alone (for the initial shape's load)
    gravity_n: np.ndarray
    bay_m: float

    @property
    def n_dofs(self) -> int:
        return self.dofs.n_total

    @property
    def element_m(self) -> float:
        return self.element.length_m

    @property
    def rail_length_m(self) -> float:
        return (len(self.dofs.rail_w) - 1) * self.element_m


def build_system(rail: RailParams, track: TrackParams, vehicles: list[VehicleParams],
                 gravity_m_s2: float) -> LinearSystem:
    dofs = number_dofs(track, [len(v.masses_kg) for v in vehicles])
    n = dofs.n_total
    mass, damping, stiffness, geo = Triplets(n), Triplets(n), Triplets(n), Triplets(n)
    h = track.sleeper_spacing_m / track.elements_per_bay
    elem = BeamElement.from_params(rail, h)
    k_geo = geometric_stiffness(rail.axial_force_n, h)
    for node in range(len(dofs.rail_w) - 1):
        ed = [dofs.rail_w[node], dofs.rail_theta[node], dofs.rail_w[node + 1], dofs.rail_theta[node + 1]]
        stiffness.add_block(ed, elem.stiffness)
        mass.add_block(ed, elem.mass)
        geo.add_block(ed, k_geo)
    rail_w_at_sleeper = dofs.rail_w[:: track.elements_per_bay]
    assemble_support(track, rail_w_at_sleeper, dofs.sleeper, dofs.soil, mass, damping, stiffness)
    gravity = np.zeros(n)
    for vehicle, chain in zip(vehicles, dofs.vehicle):
        assemble_vehicle(vehicle, chain, gravity_m_s2, mass, damping, stiffness, gravity)
    return LinearSystem(dofs, elem, mass.to_csr(), damping.to_csr(), stiffness.to_csr(), geo.to_csr(),
                        gravity, track.sleeper_spacing_m)


def shift_map(dofs: DofMap, elements_per_bay: int) -> np.ndarray:
    """src[i] = the DOF whose state moves to DOF i when the window advances one bay; -1: new track."""
    src = np.full(dofs.n_total, -1, dtype=np.int64)
    e = elements_per_bay
    src[dofs.rail_w[:-e]] = dofs.rail_w[e:]
    src[dofs.rail_theta[:-e]] = dofs.rail_theta[e:]
    src[dofs.sleeper[:-1]] = dofs.sleeper[1:]
    src[dofs.soil[:-1].ravel()] = dofs.soil[1:].ravel()
    for chain in dofs.vehicle:
        src[chain] = chain
    return src
