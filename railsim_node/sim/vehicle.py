"""Vehicles on one rail: the 1/8-car chain of Tab. 1, a bogie, a four-axle wagon, a train.

The paper's 1/8-car model, top to bottom: car body (m_bg4) -(k_bg34, C_bg4)- bogie (m_bg3)
-(k_bg23, C_bg3)- wheelset (m_bg2) -(k_bg12, C_bg2)- contact mass (m_bg1) -(Hertz)- rail. With
contact_mass_kg = 0 the wheelset itself is in contact and k_bg12, C_bg2 drop out.

Several wheels use the same values shared out per rail the way the 1/8 car implies: per rail side
a bogie frame weighs 2 m_bg3 and rests on each wheelset through (k_bg23, C_bg3); it carries its
share of the car body through (2 k_bg34, 2 C_bg4) at its pivot; a wagon's half body weighs
4 m_bg4. Bodies are rigid bars that bounce and pitch (small angles; pitch inertia of a uniform bar:
the car body over `wagon_length_m`, a bogie frame over 1.25 axle spacings). Couplers carry no
vertical force, so the wagons of a train are independent. A wagon's payload (`train.payloads`,
`train.loads`) is mass on its car body, shared out like it (1/8 per wheel's chain). The static
wheel loads follow from the vehicle's statics on rigid supports (plus each wheel's `extra_load_n`).

Displacements are positive downwards; a body's pitch theta moves its point at offset d (forward
positive) down by theta * d.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import Scenario, TrainParams, VehicleParams
from .train_wheels import wagon_payloads_kg


@dataclass(frozen=True)
class VehicleModel:
    """Linear vehicle on the rail: small dense matrices over its own DOFs."""

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    gravity_n: np.ndarray  # static loads (weights and extra loads), down positive
    contact: np.ndarray  # per wheel: local DOF in contact with the rail
    chain: np.ndarray  # per wheel: local DOFs (car body, bogie, wheelset, contact mass), -1 if absent
    wheel_offset_m: np.ndarray  # per wheel: x relative to the leading wheel (<= 0)
    dof_names: list[str]

    @property
    def n_dofs(self) -> int:
        return int(self.mass.shape[0])

    @property
    def n_wheels(self) -> int:
        return int(self.contact.size)

    def static_wheel_loads_n(self) -> np.ndarray:
        """Load of each wheel on rigid supports (vehicle statics, contact DOFs held)."""
        n = self.n_dofs
        free = np.setdiff1d(np.arange(n), self.contact)
        k = self.stiffness
        u_free = np.linalg.solve(k[np.ix_(free, free)], self.gravity_n[free])
        return self.gravity_n[self.contact] - k[np.ix_(self.contact, free)] @ u_free

    def hang_on(self, contact_displacement_m: np.ndarray) -> np.ndarray:
        """Static displacements of all vehicle DOFs with the contact DOFs at the given values."""
        n = self.n_dofs
        free = np.setdiff1d(np.arange(n), self.contact)
        k = self.stiffness
        u = np.zeros(n)
        u[self.contact] = contact_displacement_m
        u[free] = np.linalg.solve(k[np.ix_(free, free)],
                                  self.gravity_n[free] - k[np.ix_(free, self.contact)] @ u[self.contact])
        return u


class _Builder:
    def __init__(self, gravity_m_s2: float):
        self.g = gravity_m_s2
        self.masses: list[float] = []
        self.names: list[str] = []
        self.springs: list[tuple[dict[int, float], float, float]] = []
        self.extra: dict[int, float] = {}

    def body(self, name: str, mass: float, pitch_inertia: float | None = None) -> tuple[int, int]:
        """Add a body; returns (bounce DOF, pitch DOF or -1)."""
        z = len(self.masses)
        self.masses.append(mass)
        self.names.append(f"{name}.z")
        if pitch_inertia is None:
            return z, -1
        self.masses.append(pitch_inertia)
        self.names.append(f"{name}.pitch")
        return z, z + 1

    def link(self, upper: tuple[int, int, float], lower: tuple[int, int, float], k: float, c: float) -> None:
        """Spring and damper between a point of one body (z, pitch, offset) and one of another."""
        vec: dict[int, float] = {}
        for (z, pitch, d), sign in ((upper, 1.0), (lower, -1.0)):
            vec[z] = vec.get(z, 0.0) + sign
            if pitch >= 0:
                vec[pitch] = vec.get(pitch, 0.0) + sign * d
        self.springs.append((vec, k, c))

    def build(self, contact: list[int], chain: list[list[int]], offsets: list[float]) -> VehicleModel:
        n = len(self.masses)
        m = np.diag(self.masses)
        k, c = np.zeros((n, n)), np.zeros((n, n))
        for vec, kv, cv in self.springs:  # a spring touches at most four DOFs: add its entries only
            for i, wi in vec.items():
                for j, wj in vec.items():
                    k[i, j] += kv * (wi * wj)
                    c[i, j] += cv * (wi * wj)
        gravity = np.array([mass * self.g if name.endswith(".z") else 0.0 for mass, name in zip(self.masses, self.names)])
        for dof, load in self.extra.items():
            gravity[dof] += load
        return VehicleModel(m, c, k, gravity, np.array(contact, dtype=np.int64), np.array(chain, dtype=np.int64),
                            np.array(offsets, dtype=float), self.names)


def _wheel_below(b: _Builder, v: VehicleParams, name: str, frame: tuple[int, int, float]) -> tuple[int, int]:
    """Wheelset (and contact mass) hung under a point of a frame; returns (wheelset, contact DOF)."""
    ws, _ = b.body(f"{name}.wheelset", v.wheelset_mass_kg)
    b.link(frame, (ws, -1, 0.0), v.primary_stiffness_n_m, v.primary_damping_n_s_m)
    if v.contact_mass_kg <= 0:
        return ws, ws
    cm, _ = b.body(f"{name}.contact_mass", v.contact_mass_kg)
    b.link((ws, -1, 0.0), (cm, -1, 0.0), v.wheel_stiffness_n_m, v.wheel_damping_n_s_m)
    return ws, cm


def _bogie(b: _Builder, v: VehicleParams, t: TrainParams, name: str, body: tuple[int, int, float],
           centre_offset: float, contact, chain, offsets) -> None:
    half = t.axle_spacing_m / 2
    frame_len = 1.25 * t.axle_spacing_m
    mass = 2 * v.bogie_mass_kg
    bz, bp = b.body(f"{name}.bogie", mass, mass * frame_len**2 / 12)
    b.link(body, (bz, bp, 0.0), 2 * v.secondary_stiffness_n_m, 2 * v.secondary_damping_n_s_m)
    for j, d in enumerate((+half, -half)):
        ws, cd = _wheel_below(b, v, f"{name}.axle{j}", (bz, bp, d))
        contact.append(cd)
        chain.append([body[0], bz, ws, cd if cd != ws else -1])
        offsets.append(centre_offset + d)


def build_vehicle(sc: Scenario) -> VehicleModel:
    v, t = sc.vehicle, sc.train
    b = _Builder(sc.gravity_m_s2)
    contact: list[int] = []
    chain: list[list[int]] = []
    offsets: list[float] = []
    body_mass_kg = v.car_body_mass_kg + wagon_payloads_kg(t) / 8  # per wheel's chain, per wagon
    if t.layout == "single":
        body, _ = b.body("car_body", body_mass_kg[0])
        bogie, _ = b.body("bogie", v.bogie_mass_kg)
        b.link((body, -1, 0.0), (bogie, -1, 0.0), v.secondary_stiffness_n_m, v.secondary_damping_n_s_m)
        ws, cd = _wheel_below(b, v, "wheel0", (bogie, -1, 0.0))
        contact.append(cd)
        chain.append([body, bogie, ws, cd if cd != ws else -1])
        offsets.append(0.0)
    elif t.layout == "bogie":
        body, _ = b.body("car_body", 2 * body_mass_kg[0])
        _bogie(b, v, t, "bogie0", (body, -1, 0.0), -t.axle_spacing_m / 2, contact, chain, offsets)
    else:
        n_wagons = t.wagons if t.layout == "train" else 1
        for k in range(n_wagons):
            lead = -k * t.wagon_length_m
            centre = lead - t.axle_spacing_m / 2 - t.bogie_spacing_m / 2
            mass = 4 * body_mass_kg[k]
            cz, cp = b.body(f"wagon{k}.car_body", mass, mass * t.wagon_length_m**2 / 12)
            for j, d in enumerate((+t.bogie_spacing_m / 2, -t.bogie_spacing_m / 2)):
                _bogie(b, v, t, f"wagon{k}.bogie{j}", (cz, cp, d), centre + d, contact, chain, offsets)
    for w in t.wheels:
        if w.extra_load_n:
            b.extra[chain[w.index][2]] = b.extra.get(chain[w.index][2], 0.0) + w.extra_load_n
    return b.build(contact, chain, offsets)
