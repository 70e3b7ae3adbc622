"""`Simulation`: the wheel-track model stepped in blocks, deterministic, at flat memory.

    sim = Simulation(load_scenario())
    block = sim.step(1000)             # or sim.advance_to(0.1), sim.run()
    block.contact_normal_force_n       # (samples, wheels)
    sim.track_state()                  # the whole deformed rail, sleepers and soil (3D view)
    sim.summary()                      # peak force, contact loss, real-time factor, ...

The static model (matrices, factorisation, precomputed columns) is built once; the mutable state
lives in `SimState`. `simulation.py` is the only place that knows how the numba kernel is called.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from dataclasses import dataclass, field, fields

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import RailsimError
from . import blocklu, local_set
from .accuracy import AccuracyWarning, resolution
from . import integrator as ker
from . import kernel_types as kt
from .contact import contact_hertz_constant, hysteresis_factor, winkler_coefficient
from .irregularity import RailShape, SurfaceTable
from .params import ParameterError, Scenario, TrackParams, WheelParams
from .probes import Probe, ProbeMatrices
from .rail import shape_values
from .track import LinearSystem, build_system, full_bays
from .train_wheels import drawn_wheels
from .vehicle import build_vehicle
from .wheel import WheelProfile, centre_trajectory, initial_rotation_rad, flat_depth_m

CHAIN_MAX = 4
CONTACT_ZONE_MARGIN_M = 0.02
# What the precomputed columns of K_eff^-1 and the local buffers may take (docs/performance.md).
MEMORY_LIMIT_BYTES = 4 * 2**30
# solver.initial_state = rolling: the state at t = 0 is the equilibrium rolling steadily with the
# wheels, u(t) = U(x0 + V t), not at rest: a bowl at rest that must suddenly move at V sends a
# start transient to the site (a round group started 6.1 m before it: the rail-foot acceleration 3
# times its own peak; docs/validation.md, "A round group's start"). v = V dU/dx and a = V^2 d2U/dx2,
# by central differences over this shift of the wheels: short against the rail's decay length
# (0.84 m), long against Newton's 1e-13 m.
ROLLING_SHIFT_M = 5e-3


def wheel_params(sc: Scenario) -> list[WheelParams]:
    """Each wheel's parameters: `wheel` for all; flats: `wheel.flats` on the leading wheel, or every
    wheel's drawn ones with `train.wheel_flats`; then `train.wheels` overrides."""
    lead = () if sc.train.wheel_flats is not None else sc.wheel.flats
    wheels = [dataclasses.replace(sc.wheel, flats=lead if i == 0 else ()) for i in range(sc.train.n_wheels)]
    for w in (*drawn_wheels(sc), *sc.train.wheels):
        t_first = w.first_flat_contact_time_s if w.first_flat_contact_time_s >= 0 else sc.wheel.first_flat_contact_time_s
        wheels[w.index] = dataclasses.replace(sc.wheel, flats=w.flats, first_flat_contact_time_s=t_first)
    return wheels


class SimulationError(RailsimError, RuntimeError):
    """The solver failed (Newton did not converge); the state is left at the last good step.

    block: the samples the failing `Simulation.step()` call computed before the failure (a
    SampleBlock, possibly empty; None when the static equilibrium failed), so that nothing computed
    is lost; time_s: the simulation time of the last good step."""

    def __init__(self, message: str, block: "SampleBlock | None" = None, time_s: float = 0.0):
        super().__init__(message)
        self.block = block
        self.time_s = time_s

    def __reduce__(self):  # keep block and time_s through pickling (sweep workers)
        return type(self), (str(self), self.block, self.time_s)


@dataclass
class TrackFields:
    """Snapshots of the whole track window at output.field_rate_hz (for the 3D view and the rail
    profile topic). Positions: rail node i at window_origin_m + i * node_spacing_m, sleeper j at
    window_origin_m + j * sleeper_spacing_m, world sleeper number first_sleeper + j.

    The kernel stores the window's state; the rail, sleeper and soil arrays are formed from it
    when first read (most readers of a block never look at the whole track)."""

    node_spacing_m: float
    sleeper_spacing_m: float
    time_s: np.ndarray  # (k,)
    window_origin_m: np.ndarray  # (k,)
    state_m: np.ndarray  # (k, DOFs): the window's displacements, reduced bays as modal coordinates
    layout: "FieldLayout"
    wheel_position_m: np.ndarray  # (k, wheels), world x
    wheel_angle_rad: np.ndarray  # (k, wheels)
    contact_normal_force_n: np.ndarray  # (k, wheels)

    @functools.cached_property
    def rail_deflection_m(self) -> np.ndarray:
        """(k, rail nodes), down positive."""
        return np.ascontiguousarray((self.layout.rail_w @ self.state_m.T).T)

    @functools.cached_property
    def sleeper_displacement_m(self) -> np.ndarray:
        """(k, sleepers)."""
        return self.state_m[:, self.layout.sleeper]

    @functools.cached_property
    def soil_displacement_m(self) -> np.ndarray:
        """(k, sleepers, 3)."""
        return self.state_m[:, self.layout.soil]

    @property
    def first_sleeper(self) -> np.ndarray:
        return np.rint(self.window_origin_m / self.sleeper_spacing_m).astype(np.int64)

    def __len__(self) -> int:
        return int(self.time_s.size)

    @classmethod
    def concatenate(cls, parts: list["TrackFields"]) -> "TrackFields":
        shared = ("node_spacing_m", "sleeper_spacing_m", "layout")
        arrays = {f.name: np.concatenate([getattr(p, f.name) for p in parts])
                  for f in fields(cls) if f.name not in shared}
        return cls(**{name: getattr(parts[0], name) for name in shared}, **arrays)


@dataclass(frozen=True)
class FieldLayout:
    """Where the whole-track quantities are in a state snapshot of the window."""

    rail_w: sp.csr_matrix  # (rail nodes, DOFs): the deflection rows of the reduced bays' expansion
    sleeper: np.ndarray  # (sleepers,)
    soil: np.ndarray  # (sleepers, 3)


@dataclass
class SampleBlock:
    """Samples at the output rate; arrays are (samples, ...)."""

    time_s: np.ndarray
    contact_normal_force_n: np.ndarray  # (k, wheels)
    contact_tangential_force_n: np.ndarray
    penetration_m: np.ndarray  # largest section penetration (negative: gap)
    contact_length_m: np.ndarray
    rail_deflection_m: np.ndarray  # under the wheel centre, down positive
    rail_velocity_m_s: np.ndarray
    rail_acceleration_m_s2: np.ndarray
    wheel_position_m: np.ndarray  # world x
    wheel_angle_rad: np.ndarray
    wheel_spin_rad_s: np.ndarray
    vehicle_displacement_m: np.ndarray  # (k, wheels, 4): car body, bogie, wheelset, contact mass
    vehicle_velocity_m_s: np.ndarray
    vehicle_acceleration_m_s2: np.ndarray
    sleeper_displacement_m: np.ndarray  # (k, observed sleepers)
    sleeper_acceleration_m_s2: np.ndarray
    soil_displacement_m: np.ndarray  # (k, observed sleepers, 3 layers)
    soil_acceleration_m_s2: np.ndarray
    newton_iterations: np.ndarray  # (k,) most iterations of any step since the previous sample
    fields: TrackFields
    probe_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (p,) every probe_every steps
    probe_values: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))  # (p, probes)

    def __len__(self) -> int:
        return int(self.time_s.size)

    @classmethod
    def concatenate(cls, blocks: list["SampleBlock"]) -> "SampleBlock":
        arrays = {f.name: np.concatenate([getattr(b, f.name) for b in blocks])
                  for f in fields(cls) if f.name != "fields"}
        return cls(**arrays, fields=TrackFields.concatenate([b.fields for b in blocks]))


@dataclass
class TrackState:
    """Snapshot of the whole window for drawing: world positions and displacements (down +)."""

    time_s: float
    rail_x_m: np.ndarray
    rail_deflection_m: np.ndarray
    sleeper_x_m: np.ndarray
    sleeper_index: np.ndarray  # world sleeper numbers
    sleeper_displacement_m: np.ndarray
    soil_displacement_m: np.ndarray  # (sleepers, 3)
    wheel_x_m: np.ndarray
    wheel_angle_rad: np.ndarray
    vehicle_displacement_m: np.ndarray  # (wheels, 4)
    contact_normal_force_n: np.ndarray


@dataclass
class SimState:
    """Everything that changes while stepping."""

    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    fnl: np.ndarray
    wheel_x: np.ndarray  # window coordinates
    wheel_theta: np.ndarray
    wheel_omega: np.ndarray
    delta_prev: np.ndarray  # (wheels, sections)
    window_origin_m: float
    steps: int = 0
    stats_w: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stats_g: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # The replay state (kernel_types.Replay) of Simulation(probe_wheels=...); empty without it.
    replay_u: np.ndarray = field(default_factory=lambda: np.zeros(0))
    replay_v: np.ndarray = field(default_factory=lambda: np.zeros(0))
    replay_a: np.ndarray = field(default_factory=lambda: np.zeros(0))
    replay_fnl: np.ndarray = field(default_factory=lambda: np.zeros(0))


INDEX = ker.INDEX


def _rolling(speed_m_s: float, shift_m: float, behind: np.ndarray, here: np.ndarray, ahead: np.ndarray):
    """Velocity and acceleration of a state that rolls with the wheels, from its equilibria with
    the wheels shift_m behind, here and ahead."""
    v = speed_m_s * (ahead - behind) / (2.0 * shift_m)
    a = speed_m_s ** 2 * (ahead - 2.0 * here + behind) / shift_m ** 2
    return v, a


def _rolling_passes(quasi_static, corrected, motion):
    """Equilibria of a state rolling steadily with the wheels, by one correction: the quasi-static
    equilibria (quasi_static(j): the wheels shifted j shifts, j = -2..2) give the state's motion
    (motion(behind, here, ahead) -> v, a), whose inertia and damping are then put back as a load
    (corrected(j, v, a), j = -1..1), so that M a + C v + K u = F holds at t = 0 to second order in
    V / c (c the track's wave speeds) instead of first. Both passes' results, by j."""
    first = {j: quasi_static(j) for j in range(-2, 3)}
    second = {j: corrected(j, *motion(first[j - 1], first[j], first[j + 1])) for j in (-1, 0, 1)}
    return first, second


def _csr(m: sp.csr_matrix) -> kt.Csr:
    return kt.Csr(indptr=m.indptr.astype(INDEX), indices=m.indices.astype(INDEX), data=m.data.astype(float))


def _shared_pattern(k: sp.csr_matrix, c: sp.csr_matrix) -> kt.SharedPattern:
    """K and C on one sparsity pattern (their union), so the kernel forms K p + C q in one pass."""
    pattern = (abs(k) + abs(c)).tocsr()
    pattern.sort_indices()
    n = k.shape[1]
    rows = np.repeat(np.arange(k.shape[0]), np.diff(pattern.indptr))
    keys = rows * n + pattern.indices  # ascending: CSR order with sorted indices
    values = []
    for m in (k, c):
        coo = m.tocoo()
        data = np.zeros(pattern.nnz)
        np.add.at(data, np.searchsorted(keys, coo.row.astype(np.int64) * n + coo.col), coo.data)
        values.append(data)
    return kt.SharedPattern(indptr=pattern.indptr.astype(INDEX), indices=pattern.indices.astype(INDEX),
                            k_val=values[0], c_val=values[1])


class Simulation:
    """The wheel-track model of one scenario. Build once, then step."""

    def __init__(self, scenario: Scenario, probes: tuple[Probe, ...] = (), probe_every: int = 1,
                 probe_wheels: tuple[int, ...] | None = None, window_phase_m: float = 0.0):
        """probes: linear read-outs at fixed world places (see probes.py), sampled every
        `probe_every` steps into SampleBlock.probe_values. probe_wheels: None, the probes read the
        whole track; else the track's response to these wheels' contact forces only (a linear
        state of the track stepped alongside, `kernel_types.Replay`): a decomposed passage's share
        of a group whose other wheels are there as context. window_phase_m (in [0, sleeper
        spacing)): the window moves when the leading wheel is this far short of a sleeper, so a
        group of a train's wheels gets the train's full and reduced bays (0: at the sleeper)."""
        self.scenario = scenario
        sc = scenario
        if not isinstance(probe_every, int) or probe_every < 1:
            raise ParameterError(f"probe_every: {probe_every!r} must be a whole number >= 1")
        self.probes = tuple(probes)
        self.probe_every = probe_every if self.probes else 0
        self.vehicle = build_vehicle(sc)
        self.n_wheels = self.vehicle.n_wheels
        self._probe_mask = self._probe_wheel_mask(probe_wheels)
        self.wheels = wheel_params(sc)
        self.wheel_offset_m = self.vehicle.wheel_offset_m
        self.static_wheel_load_n = self.vehicle.static_wheel_loads_n()
        self._setup_wheels()
        bay = sc.track.sleeper_spacing_m
        self._place_window(window_phase_m)
        sweep = [(self._lead_lo + d + self.sections_m[0], self._lead_lo + d + bay + self.sections_m[-1])
                 for d in self.wheel_offset_m]
        self.system: LinearSystem = build_system(sc.rail, self.track, self.vehicle, full_bays(self.track, sweep))
        self.dt_s = sc.solver.dt_s
        self.out_every = max(1, int(round(1.0 / (sc.output.rate_hz * self.dt_s))))
        self.output_rate_hz = 1.0 / (self.out_every * self.dt_s)
        rate = sc.output.field_rate_hz
        self.field_every = max(1, int(round(1.0 / (rate * self.dt_s)))) if rate > 0 else 0
        self.field_rate_hz = 1.0 / (self.field_every * self.dt_s) if rate > 0 else 0.0
        self._coef = ker.hht_coefficients(self.dt_s, sc.solver.hht_alpha)
        self._check_resolution()
        # Sections within this gap of contact enter Newton: more than wheel and rail can close in
        # one step at Tab. 1's maximal penetration velocity of 10 m/s.
        self._gap_limit_m = max(2e-5, 10.0 * self.dt_s)
        self._setup_window()
        self._load = self.system.gravity_n.copy()  # updated in place when the window moves
        self._initial_shape = RailShape(sc.rail.initial_shape)
        self._update_shape_load()
        self._factorise()
        self._surface = SurfaceTable(RailShape(sc.track.irregularities + sc.rail.initial_shape))
        self._cover_surface()
        self._observed = self._observed_sleepers()
        dofs = self.system.dofs
        self._field_dofs = np.arange(dofs.n_total)  # the whole state (TrackFields expands it when read)
        self._field_layout = FieldLayout(sp.csr_matrix(self.system.expansion[0::2]), dofs.sleeper, dofs.soil)
        rail = sc.rail
        self._probe_matrices = ProbeMatrices(self.probes, self.system, self.track,
                                             rail.youngs_modulus_pa * rail.second_moment_m4,
                                             sc.track.pad.stiffness_n_m, sc.track.pad.damping_n_s_m)
        self._window_cache = None
        self._compiled_steps = None
        self.state = self._static_state()
        self.static_rail_deflection_m = self._rail_deflection_now()
        self._initial_state = self._copy_state(self.state)
        self.wall_time_s = 0.0

    # --- set-up ---------------------------------------------------------------------------

    def _probe_wheel_mask(self, probe_wheels: tuple[int, ...] | None) -> np.ndarray | None:
        """The probe_wheels as a mask; refused where the track is not linear in the wheels' forces."""
        if probe_wheels is None:
            return None
        sc, n = self.scenario, self.n_wheels
        wheels = tuple(probe_wheels)
        if not wheels or len(set(wheels)) != len(wheels) or not all(
                isinstance(w, (int, np.integer)) and 0 <= w < n for w in wheels):
            raise ParameterError(f"probe_wheels: {wheels!r}; allowed: distinct wheel numbers in [0, {n - 1}]")
        if sc.track.gap_sleepers:
            raise ParameterError("track.gap_sleepers: hanging sleepers make the track nonlinear, so the "
                                 "response to some wheels alone (probe_wheels) is undefined; allowed: []")
        if sc.rail.initial_shape and sc.rail.axial_force_n != 0.0:
            raise ParameterError("rail.axial_force_n: with rail.initial_shape it loads the track without any "
                                 "wheel, which the response to some wheels (probe_wheels) leaves out; allowed: 0")
        mask = np.zeros(n, dtype=np.bool_)
        mask[list(wheels)] = True
        return mask

    def _check_resolution(self) -> None:
        """Warn (one AccuracyWarning) when dt cannot resolve the contact; the warning stays in
        `self.accuracy_warnings` for the summary."""
        v = self.scenario.vehicle
        mass = v.contact_mass_kg if v.contact_mass_kg > 0 else v.wheelset_mass_kg
        self.resolution = resolution(self.wheels, self.scenario.rail, self.static_wheel_load_n, mass,
                                     v.speed_m_s, self.dt_s)
        self.accuracy_warnings = [self.resolution.message()] if self.resolution.problems() else []
        for text in self.accuracy_warnings:
            warnings.warn(text, AccuracyWarning, stacklevel=3)

    def _place_window(self, window_phase_m: float) -> None:
        """The window's length and where the leading wheel is in it: at window x _lead_lo just after
        a shift, moving it at _lead_lo + one bay (x_lo: the window's middle, a sleeper)."""
        sc = self.scenario
        bay = sc.track.sleeper_spacing_m
        spread_bays = self._spread_bays()
        self.track = dataclasses.replace(sc.track, window_sleepers=sc.track.window_sleepers + spread_bays)
        self._x_lo = (sc.track.window_sleepers // 2 + spread_bays) * bay
        if not 0.0 <= window_phase_m < bay:
            raise ParameterError(f"window_phase_m: {window_phase_m!r} is outside the allowed range [0, {bay:g})")
        self._window_phase_m = float(window_phase_m)
        self._lead_lo = self._x_lo - self._window_phase_m

    def _spread_bays(self) -> int:
        """The bays between the leading and the last wheel. The window holds window_sleepers // 2
        bays ahead of the leading wheel and behind the last one, at most the window_sleepers limit."""
        sc = self.scenario
        bay, length = sc.track.sleeper_spacing_m, -self.wheel_offset_m.min()
        limit = next(f for f in fields(TrackParams) if f.name == "window_sleepers").metadata["range"][1]

        def spread(train_length_m: float) -> int:
            return int(math.ceil(train_length_m / bay))

        if sc.track.window_sleepers + spread(length) <= limit:
            return spread(length)
        wagons, wagon_m = sc.train.wagons, sc.train.wagon_length_m
        fits = next((k for k in range(wagons - 1, 0, -1)
                     if sc.track.window_sleepers + spread(length - (wagons - k) * wagon_m) <= limit), 0)
        raise ParameterError(
            f"train.wagons: {wagons} wagons ({length:.0f} m from the first to the last wheel) need a window of "
            f"track.window_sleepers + {spread(length)} sleepers, more than {limit:g}; allowed range [1, {fits}] "
            f"with track.window_sleepers = {sc.track.window_sleepers}")

    def _setup_wheels(self) -> None:
        sc = self.scenario
        self.profiles = [WheelProfile.from_params(w) for w in self.wheels]
        self._tables = np.stack([p.table_m for p in self.profiles])
        self._radii = np.array([w.radius_m for w in self.wheels])
        self._speed = np.full(self.n_wheels, sc.vehicle.speed_m_s)
        reach = max([f.length_m / 2 for w in self.wheels for f in w.flats] + [0.0])
        half_zone = reach + CONTACT_ZONE_MARGIN_M
        ds = sc.contact.section_length_m
        n_half = int(math.ceil(half_zone / ds))
        self.sections_m = (np.arange(-n_half, n_half) + 0.5) * ds  # the contact zone (both models)
        self._hertz = np.array([contact_hertz_constant(sc.contact, w, sc.rail) for w in self.wheels])
        self._winkler_ds = np.array([winkler_coefficient(w, sc.rail, k) * ds for w, k in zip(self.wheels, self._hertz)])
        self._damping_s_m = np.array([hysteresis_factor(sc.contact, load) for load in self.static_wheel_load_n])
        self._friction = np.full(self.n_wheels, sc.contact.friction_coefficient)
        self._creep_saturation = np.full(self.n_wheels, sc.contact.creep_saturation)
        self._spin_inertia = np.full(self.n_wheels, sc.vehicle.wheel_spin_inertia_kg_m2)
        self._setup_points()
        depth = [flat_depth_m(w.radius_m, f) for w in self.wheels for f in w.flats]
        self.max_flat_depth_m = max(depth + [0.0])

    def _setup_points(self) -> None:
        """The kernel's contact points: the sections, or (point model) one point at the rigid
        wheel's lowest point, with its centre trajectory; and a lower bound of their tread height."""
        sc = self.scenario
        self._point_model = sc.contact.model == "point"
        self._rail_at_lowest_point = sc.contact.sections_rail == "lowest_point" and not self._point_model
        if self._point_model or self._rail_at_lowest_point:
            paths = [centre_trajectory(w, p, sc.contact.point_geometry) for w, p in zip(self.wheels, self.profiles)]
            self._centre_drop = np.stack([drop for drop, _ in paths])
            self._pivot_offset = np.stack([offset for _, offset in paths])
        else:
            self._centre_drop = self._pivot_offset = np.zeros((self.n_wheels, 2))  # not read by the sections
        if self._point_model:
            self._contact_points_m = np.zeros(1)
            self._tread_floor = self._centre_drop.min(axis=1)[:, None]
            return
        self._contact_points_m = self.sections_m
        # Lower bound of each section's tread height: a round wheel of the series' largest radius.
        r_max = np.array([p.radius_m + p.table_m.max() for p in self.profiles])
        self._tread_floor = self._radii[:, None] - np.sqrt(r_max[:, None] ** 2 - self.sections_m[None, :] ** 2)

    def _setup_window(self) -> None:
        sc, sys_ = self.scenario, self.system
        bay = sys_.bay_m
        n_sl = sc.track.window_sleepers
        x0 = sc.vehicle.start_position_m
        self._origin0 = math.floor((x0 + self._window_phase_m) / bay) * bay - self._x_lo
        self._wheel_x0 = x0 - self._origin0 + self.wheel_offset_m
        ahead = sys_.rail_length_m - (self._x_lo + bay)
        behind = self._wheel_x0.min()
        margin = (2 + sc.track.end_layer_bays) * bay
        if ahead < self.sections_m[-1] + margin or behind < -self.sections_m[0] + margin:
            raise ParameterError(f"track.window_sleepers: {n_sl} is too short for the contact zone and the "
                                 f"{sc.track.end_layer_bays} end-layer bays (track.end_layer_bays); allowed "
                                 f"range [8, 2000] with at least 2 bays between the contact zone and each end layer")

    def _column_dofs(self) -> np.ndarray:
        """Every DOF a local force can act on: the contact DOFs, the rail nodes each wheel's
        sections can reach between two window shifts, the hanging sleepers' pad DOFs."""
        sys_, dofs = self.system, self.system.dofs
        h = sys_.element_m
        need = [dofs.contact]
        for d in self.wheel_offset_m:
            lo = self._lead_lo + d + self.sections_m[0] - 2 * h
            hi = self._lead_lo + d + sys_.bay_m + self.sections_m[-1] + 2 * h
            nodes = np.arange(max(0, int(lo / h)), min(dofs.n_nodes, int(hi / h) + 2))
            if (dofs.rail_w[nodes] < 0).any():
                raise ParameterError("track.full_bays: the full-FE zone does not cover the contact zone; "
                                     "allowed range [1, 1000]")
            need += [dofs.rail_w[nodes], dofs.rail_theta[nodes]]
        if self.scenario.track.gap_sleepers:
            need += [dofs.rail_w[:: self.track.elements_per_bay], dofs.sleeper]
        return np.unique(np.concatenate(need))

    @property
    def local_capacity(self) -> int:
        """An upper bound of the local set's size, the length of the kernel's local buffers: each
        wheel's contact DOF, the (w, theta) DOFs of every rail node under its sections
        (floor(span / h) + 2 elements at most), two DOFs per hanging sleeper."""
        span = self.sections_m[-1] - self.sections_m[0]
        nodes = int(math.floor(span / self.system.element_m)) + 3
        return self.n_wheels * (1 + 2 * nodes) + 2 * len(self.scenario.track.gap_sleepers)

    def _check_memory(self, n_columns: int) -> None:
        """Refuse a scenario whose precomputed columns of K_eff^-1 and local buffers would not fit."""
        n, cap = self.system.n_dofs, self.local_capacity
        need_bytes = 8 * (n_columns * n + 3 * cap * cap)
        if need_bytes > MEMORY_LIMIT_BYTES:
            per_wheel = need_bytes / self.n_wheels ** 2  # both factors grow with the wheels
            fits = int(math.sqrt(MEMORY_LIMIT_BYTES / per_wheel)) // 4
            raise ParameterError(
                f"train.wagons: {self.scenario.train.wagons} wagons need {need_bytes / 2**30:.3g} GiB for the "
                f"columns of K_eff^-1 and the local buffers (limit {MEMORY_LIMIT_BYTES / 2**30:g} GiB); "
                f"allowed range [1, about {max(1, fits)}] for this track")

    def _factorise(self) -> None:
        sys_, c = self.system, self._coef
        scale = 1.0 + self.scenario.solver.hht_alpha
        k_eff = (c[0] * sys_.mass + scale * c[1] * sys_.damping + scale * sys_.stiffness).tocsc()
        need = self._column_dofs()
        self._check_memory(need.size)
        self._factor = blocklu.factorise(k_eff)
        col_slot = np.full(sys_.n_dofs, -1, dtype=np.int64)
        col_slot[need] = np.arange(need.size)
        self._model = kt.Model(kc=_shared_pattern(sys_.stiffness, sys_.damping), factor=self._factor,
                               cols=blocklu.inverse_columns(self._factor, need, sys_.n_dofs), col_slot=col_slot,
                               load_n=self._load)
        self._scratch = kt.scratch_buffers(sys_.n_dofs, self._factor.size, self.local_capacity, self.n_wheels,
                                           self._contact_points_m.size, len(self.scenario.track.gap_sleepers))
        self._setup_replay()
        solver = self.scenario.solver
        self._solver = kt.Solver(coef=self._coef, newton_tol_m=solver.newton_tol_m,
                                 newton_max_iter=solver.newton_max_iter)
        dofs = sys_.dofs
        self._rail = kt.Rail(element_m=sys_.element_m, shear_parameter=sys_.element.shear_parameter,
                             w_dof=dofs.rail_w, theta_dof=dofs.rail_theta, sleeper_dof=dofs.sleeper)

    def _setup_replay(self) -> None:
        """The replay's model (the window's matrices, no constant load) and work arrays; empty ones
        when the probes read the whole state."""
        if self._probe_mask is None:
            self._replay_model, self._replay_phi = self._model, np.zeros(0)
            self._replay_work = kt.step_buffers(0, 0, 0, 0)
            return
        n, cap = self.system.n_dofs, self.local_capacity
        self._replay_model = self._model._replace(load_n=np.zeros(n))
        self._replay_phi = np.zeros(cap)
        self._replay_work = kt.step_buffers(n, self._factor.size, cap, 0)

    def _observed_sleepers(self) -> np.ndarray:
        sc = self.scenario
        if sc.output.observed_sleepers:
            return np.array(sc.output.observed_sleepers, dtype=np.int64)
        x_hit = sc.vehicle.start_position_m + sc.vehicle.speed_m_s * sc.wheel.first_flat_contact_time_s
        return np.array([int(round(x_hit / self.system.bay_m))], dtype=np.int64)

    @property
    def observed_sleepers(self) -> np.ndarray:
        """World numbers of the sleepers whose motion the sample blocks carry."""
        return self._observed.copy()

    def _window_sleeper0(self, origin: float) -> int:
        return int(round(origin / self.system.bay_m))

    def _obs_dofs(self, origin: float) -> np.ndarray:
        dofs = self.system.dofs
        first = self._window_sleeper0(origin)
        out = np.full((self._observed.size, 4), -1, dtype=np.int64)
        for i, world in enumerate(self._observed):
            k = world - first
            if 0 <= k < len(dofs.sleeper):
                out[i] = [dofs.sleeper[k], *dofs.soil[k]]
        return out

    def _window_args(self, origin: float):
        """The kernel's arguments that depend on where the window is (hanging-sleeper pads, observed
        sleepers, probe rows), built once per window position, not on every call of step()."""
        if self._window_cache is None or self._window_cache[0] != origin:
            probe_rows = tuple(_csr(m) for m in self._probe_matrices.build(origin))
            self._window_cache = (origin, (self._pads(origin), self._obs_dofs(origin), probe_rows))
        return self._window_cache[1]

    def _pads(self, origin: float) -> kt.Pads:
        dofs = self.system.dofs
        first = self._window_sleeper0(origin)
        gaps = self.scenario.track.gap_sleepers
        r = np.full(len(gaps), -1, dtype=np.int64)
        s = np.full(len(gaps), -1, dtype=np.int64)
        for i, gs in enumerate(gaps):
            k = gs.sleeper - first
            if 0 <= k < len(dofs.sleeper):
                r[i] = dofs.rail_w[k * self.track.elements_per_bay]
                s[i] = dofs.sleeper[k]
        pad = self.scenario.track.pad
        return kt.Pads(rail_dof=r, sleeper_dof=s, gap_m=np.array([gs.gap_m for gs in gaps], dtype=float),
                       stiffness_n_m=pad.stiffness_n_m, damping_n_s_m=pad.damping_n_s_m)

    def _wheels(self, wheel_x, wheel_theta, wheel_omega, delta_prev, origin: float) -> kt.Wheels:
        return kt.Wheels(x_m=wheel_x, theta_rad=wheel_theta, omega_rad_s=wheel_omega, speed_m_s=self._speed,
                         radius_m=self._radii, tables=self._tables, contact_dof=self.system.dofs.contact,
                         winkler_ds=self._winkler_ds, damping_s_m=self._damping_s_m, point_model=self._point_model,
                         rail_at_lowest_point=self._rail_at_lowest_point, hertz_n_m1p5=self._hertz,
                         centre_drop_m=self._centre_drop, pivot_offset_m=self._pivot_offset,
                         friction=self._friction, creep_saturation=self._creep_saturation,
                         spin_inertia_kg_m2=self._spin_inertia, sections_m=self._contact_points_m,
                         tread_floor_m=self._tread_floor, delta_prev=delta_prev,
                         window_origin_m=origin, x_shift_m=self._lead_lo + self.system.bay_m,
                         candidate_gap_m=self._gap_limit_m)

    def _surface_args(self) -> kt.Surface:
        table = self._surface
        return kt.Surface(values_m=table.values_m, origin_m=table.origin_m, spacing_m=table.spacing_m,
                          max_m=table.max_m)

    def _cover_surface(self, origin: float | None = None, wheel_x: np.ndarray | None = None) -> None:
        origin = self._origin0 if origin is None else origin
        wheel_x = self._wheel_x0 if wheel_x is None else wheel_x
        lo = origin + wheel_x.min() + self.sections_m[0] - 0.01
        hi = origin + wheel_x.max() + self.system.bay_m + self.sections_m[-1] + 0.01
        self._surface.cover(lo, hi)

    def _update_shape_load(self, origin: float | None = None) -> None:
        """Load -K_G w0 of the initial rail shape w0 under the axial force (nothing without either)."""
        sc = self.scenario
        self._load[:] = self.system.gravity_n
        if not sc.rail.initial_shape or sc.rail.axial_force_n == 0.0:
            return
        origin = self._origin0 if origin is None else origin
        sys_ = self.system
        x = origin + sys_.element_m * np.arange(sys_.dofs.n_nodes)
        eps = 1e-5
        w0 = np.zeros(2 * sys_.dofs.n_nodes)  # full nodal (w, theta), down positive
        w0[0::2] = -self._initial_shape.height_m(x)
        w0[1::2] = -(self._initial_shape.height_m(x + eps) - self._initial_shape.height_m(x - eps)) / (2 * eps)
        self._load -= sys_.expansion.T @ (sys_.geometric_full @ w0)

    # --- static equilibrium -----------------------------------------------------------------

    def _local_geometry(self, u, wheel_x, wheel_theta, origin):
        """Contact geometry and local set for the static solve, in work arrays of its own."""
        local, _ = kt.local_buffers(self.system.n_dofs, self.local_capacity, self.n_wheels, self._contact_points_m.size)
        wheels = self._wheels(wheel_x, wheel_theta, np.zeros(self.n_wheels), np.zeros_like(self._tread_floor),
                              origin)
        m = local_set.prepare(u, wheels, self._rail, self._surface_args(), self._pads(origin), local)
        return m, local

    def _static_forces(self, u, m, local, origin):
        """Local forces without rate terms at u, their Jacobian, each section's penetration and force."""
        pads = self._pads(origin)
        zeros = np.zeros(pads.rail_dof.size)
        law = kt.ForceLaw(winkler_ds=self._winkler_ds, damping_s_m=self._damping_s_m, point_model=self._point_model,
                          hertz_n_m1p5=self._hertz, delta_prev=np.zeros_like(self._tread_floor), dt_s=1.0, static=True, pads=pads, c1=0.0,
                          pad_dn=zeros, pad_vn=zeros)
        phi, jac = np.zeros(m), np.zeros((m, m))
        local_set.forces(u[local.loc_dofs[:m]].copy(), m, local, law, phi, jac)
        return phi, jac

    def _static_state(self) -> SimState:
        """Vehicle and track at t = 0 (`solver.initial_state`): in equilibrium at rest, or rolling
        steadily with the wheels at the scenario's speed (`ROLLING_SHIFT_M`)."""
        sc = self.scenario
        theta0 = np.array([initial_rotation_rad(w, sc.vehicle.speed_m_s) for w in self.wheels])
        if sc.solver.initial_state == "static":
            return self._state_at_rest(theta0)
        speed, d = sc.vehicle.speed_m_s, ROLLING_SHIFT_M
        # The track and the contact masses follow the rolling wheels; the sprung masses above them,
        # far below the sleeper-passing frequency, do not: they start at rest.
        follows = np.zeros(self.system.n_dofs)
        follows[:self.system.dofs.n_track] = 1.0
        follows[self.system.dofs.contact] = 1.0

        track = np.arange(self.system.dofs.n_track)
        track_lu = spla.splu(self.system.stiffness[track][:, track].tocsc())  # no stiffness couples track and vehicle

        def solve(j: int, extra: np.ndarray | None):
            # The wheels move, they do not turn: a flat at the rail at t = 0 stays where it was.
            u, fnl, local = self._equilibrium(self._wheel_x0 + j * d, theta0, extra)
            # The track part as the same linear function of its loads as the replay's: the replays of
            # complementary wheels then add up to it to rounding, not to Newton's tolerance (which
            # the second differences multiply by (V / d)^2).
            u[track] = track_lu.solve((self._load + fnl if extra is None else self._load + extra + fnl)[track])
            return u, fnl, local

        def rolled(*states):
            v, a = _rolling(speed, d, *(r[0] for r in states))
            return follows * v, follows * a

        first, second = _rolling_passes(lambda j: solve(j, None),
                                        lambda j, v, a: solve(j, self._motion_load(v, a)), rolled)
        v, a = rolled(second[-1], second[0], second[1])
        u, fnl, local = second[0]
        st = self._initial(u, v, a, fnl, local, theta0)
        if self._probe_mask is not None:
            self._replay_rolling(st, first, second, track_lu)
        return st

    def _state_at_rest(self, theta0: np.ndarray) -> SimState:
        u, fnl, local = self._equilibrium(self._wheel_x0, theta0)
        st = self._initial(u, np.zeros_like(u), np.zeros_like(u), fnl, local, theta0)
        if self._probe_mask is not None:
            track = np.arange(self.system.dofs.n_track)
            st.replay_u, st.replay_v, st.replay_a = (np.zeros(self.system.n_dofs) for _ in range(3))
            st.replay_fnl = self._probe_forces(fnl, local)
            st.replay_u[track] = spla.spsolve(self.system.stiffness[track][:, track].tocsc(), st.replay_fnl[track])
        return st

    def _initial(self, u, v, a, fnl, local, theta0) -> SimState:
        # local.delta: the candidates' penetrations at u, the others' under the guess (all far from contact).
        st = SimState(u=u, v=v, a=a, fnl=fnl, wheel_x=self._wheel_x0.copy(),
                      wheel_theta=theta0, wheel_omega=self._speed / self._radii,
                      delta_prev=local.delta.copy(), window_origin_m=self._origin0)
        st.stats_w = np.zeros((self.n_wheels, ker.S_WHEEL_FIELDS))
        st.stats_w[:, ker.S_LOSS_START] = -1.0
        st.stats_g = np.zeros(ker.G_FIELDS)
        return st

    def _motion_load(self, v: np.ndarray, a: np.ndarray, dofs: np.ndarray | None = None) -> np.ndarray:
        """The load that the inertia and damping of a motion v, a put on the state (on `dofs` only,
        their motion given, if not None)."""
        m, c = self.system.mass, self.system.damping
        if dofs is not None:
            m, c = m[dofs][:, dofs], c[dofs][:, dofs]
        return -(m @ a + c @ v)

    def _replay_rolling(self, st: SimState, first: dict, second: dict, track_lu) -> None:
        """The replay state at t = 0 (the track alone under the probe wheels' forces) rolling the
        same way, with the forces of the same equilibria, so that the replays of the groups still
        add up to the track's part of the whole state."""
        speed, d = self.scenario.vehicle.speed_m_s, ROLLING_SHIFT_M
        track = np.arange(self.system.dofs.n_track)

        def replay(j: int, extra: np.ndarray | None):
            f = self._probe_forces(*(first if extra is None else second)[j][1:])[track]
            return track_lu.solve(f if extra is None else f + extra)

        _, replays = _rolling_passes(lambda j: replay(j, None),
                                     lambda j, v, a: replay(j, self._motion_load(v, a, track)),
                                     lambda *states: _rolling(speed, d, *states))
        v, a = _rolling(speed, d, replays[-1], replays[0], replays[1])
        st.replay_u, st.replay_v, st.replay_a = (np.zeros(self.system.n_dofs) for _ in range(3))
        st.replay_u[track], st.replay_v[track], st.replay_a[track] = replays[0], v, a
        st.replay_fnl = self._probe_forces(st.fnl, second[0][2])

    def _equilibrium(self, wheel_x: np.ndarray, wheel_theta: np.ndarray, extra_load_n: np.ndarray | None = None):
        """Static equilibrium with the wheels at wheel_x under gravity and extra_load_n (Newton on
        the full sparse system): the state u, the local forces, and the local set they act on."""
        sys_, origin = self.system, self._origin0
        u = self._static_guess(wheel_x)
        load = self._load if extra_load_n is None else self._load + extra_load_n
        m, local = self._local_geometry(u, wheel_x, wheel_theta, origin)
        loc = local.loc_dofs[:m].astype(np.int64)
        k = sys_.stiffness.tocsc()
        for _ in range(60):
            phi, jac = self._static_forces(u, m, local, origin)
            fnl = np.zeros(sys_.n_dofs)
            fnl[loc] = phi
            resid = k @ u - load - fnl
            rows, cols = np.nonzero(jac)  # the same matrix as all m x m entries (sparse sums drop zeros)
            j = k - sp.csc_matrix((jac[rows, cols], (loc[rows], loc[cols])), shape=k.shape)
            du = spla.spsolve(j.tocsc(), -resid)
            u += du
            if np.abs(du).max() < 1e-13:
                break
        else:
            raise SimulationError("static equilibrium: Newton did not converge in 60 iterations")
        phi, _ = self._static_forces(u, m, local, origin)
        fnl = np.zeros(sys_.n_dofs)
        fnl[loc] = phi
        return u, fnl, local

    def _probe_forces(self, fnl: np.ndarray, local: kt.LocalSet) -> np.ndarray:
        """The probe wheels' share of the local forces on the track."""
        dofs = self.system.dofs
        out = np.zeros(self.system.n_dofs)
        for w in np.flatnonzero(self._probe_mask):
            loc = local.loc_dofs[local.bounds[w]:local.bounds[w + 1]].astype(np.int64)
            loc = loc[loc != dofs.contact[w]]
            out[loc] = fnl[loc]
        return out

    def _static_guess(self, wheel_x: np.ndarray) -> np.ndarray:
        """Track under the static wheel loads, the vehicle hung on the contact points above it."""
        sys_, dofs = self.system, self.system.dofs
        track = np.arange(dofs.n_track)
        f = np.zeros(sys_.n_dofs)
        h = sys_.element_m
        for w, x in enumerate(wheel_x):
            e = int(x // h)
            n = np.array(shape_values(x / h - e, h, sys_.element.shear_parameter))
            f[[dofs.rail_w[e], dofs.rail_theta[e], dofs.rail_w[e + 1], dofs.rail_theta[e + 1]]] += \
                n * self.static_wheel_load_n[w]
        u = np.zeros(sys_.n_dofs)
        k_track = sys_.stiffness[track][:, track].tocsc()
        u[track] = spla.spsolve(k_track, f[track])
        contact = np.empty(self.n_wheels)
        for w, x in enumerate(wheel_x):
            rail = ker.rail_field_at(x, self._rail, u)
            contact[w] = rail + (self.static_wheel_load_n[w] / self._hertz[w]) ** (2 / 3)
        u[dofs.vehicle] = self.vehicle.hang_on(contact)
        return u

    # --- stepping --------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        return self.state.steps * self.dt_s

    @property
    def steps(self) -> int:
        return self.state.steps

    def _shift(self) -> None:
        st = self.state
        replay = self._probe_mask is not None
        for name in ("u", "v", "a") + (("replay_u", "replay_v", "replay_a") if replay else ()):
            setattr(st, name, self.system.shift @ getattr(st, name))
        st.fnl = self.system.force_shift @ st.fnl
        if replay:
            st.replay_fnl = self.system.force_shift @ st.replay_fnl
        st.wheel_x -= self.system.bay_m
        st.window_origin_m += self.system.bay_m
        self._update_shape_load(st.window_origin_m)

    def step(self, n_steps: int) -> SampleBlock:
        """Advance n_steps time steps; return the samples at the output rate they contain.

        Raises SimulationError when Newton fails; its `block` holds this call's samples up to the
        last good step (where the state is left)."""
        if not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f"n_steps: {n_steps!r} must be a whole number >= 0")
        started = time.perf_counter()
        st = self.state
        out = self._alloc_outputs(n_steps)
        done, written, written_f, written_p = 0, 0, 0, 0
        while done < n_steps:
            if st.wheel_x.max() >= self._lead_lo + self.system.bay_m:
                self._shift()
            self._cover_surface(st.window_origin_m, st.wheel_x)
            k, n_out, n_f, n_p, status = self._run_kernel(n_steps - done, out.after(written, written_f, written_p))
            st.steps += k
            done += k
            written += n_out
            written_f += n_f
            written_p += n_p
            if status != ker.STATUS_OK:
                self.wall_time_s += time.perf_counter() - started
                raise SimulationError(
                    f"Newton-Raphson did not converge within solver.newton_max_iter = "
                    f"{self.scenario.solver.newton_max_iter} iterations at t = {self.time_s:.7f} s "
                    f"(tolerance solver.newton_tol_m = {self.scenario.solver.newton_tol_m:g}); "
                    f"try a smaller solver.dt_s", block=self._block(out, written, written_f, written_p),
                    time_s=self.time_s)
        self.wall_time_s += time.perf_counter() - started
        return self._block(out, written, written_f, written_p)

    def _run_kernel(self, n_steps: int, outputs: kt.Outputs):
        """run_steps from the current state, within the current window position."""
        st = self.state
        pads, obs_dofs, (probe_u, probe_v, probe_a) = self._window_args(st.window_origin_m)
        recording = kt.Recording(obs_dofs=obs_dofs, out_every=self.out_every, field_dofs=self._field_dofs,
                                 field_every=self.field_every, probe_u=probe_u, probe_v=probe_v, probe_a=probe_a,
                                 probe_every=self.probe_every, chain_dofs=self.system.dofs.chain)
        args = (int(n_steps), int(st.steps), self._solver, self._model, kt.State(u=st.u, v=st.v, a=st.a, fnl=st.fnl),
                self._rail, self._wheels(st.wheel_x, st.wheel_theta, st.wheel_omega, st.delta_prev, st.window_origin_m),
                self._surface_args(), pads, recording, outputs, kt.Stats(per_wheel=st.stats_w, overall=st.stats_g),
                self._scratch, self._replay_args(st))
        if self._compiled_steps is None:
            result = ker.run_steps(*args)
            # numba types NamedTuple arguments in Python, field by field, on every call of the
            # dispatcher; the argument types of one Simulation never change (all its arrays are
            # C-contiguous, of fixed dtypes), so later calls go to the compiled function directly.
            self._compiled_steps = ker.run_steps.get_overload(tuple(numba.typeof(a) for a in args))
            return result
        return self._compiled_steps(*args)

    def _replay_args(self, st: SimState) -> kt.Replay:
        on = self._probe_mask is not None
        return kt.Replay(on=on, wheel_mask=self._probe_mask if on else np.zeros(self.n_wheels, dtype=np.bool_),
                         model=self._replay_model,
                         state=kt.State(u=st.replay_u, v=st.replay_v, a=st.replay_a, fnl=st.replay_fnl),
                         phi=self._replay_phi, work=self._replay_work)

    def advance_to(self, t_s: float) -> SampleBlock:
        """Step until the simulation time reaches t_s (to the nearest step)."""
        target = int(round(t_s / self.dt_s))
        return self.step(max(0, target - self.state.steps))

    def run(self, progress=None, chunk_steps: int = 20000) -> SampleBlock:
        """Run to solver.duration_s; progress(fraction) is called after every chunk."""
        total = int(round(self.scenario.solver.duration_s / self.dt_s))
        blocks = []
        while self.state.steps < total:
            blocks.append(self.step(min(chunk_steps, total - self.state.steps)))
            if progress:
                progress(self.state.steps / total)
        return SampleBlock.concatenate(blocks) if blocks else self.step(0)

    def reset(self) -> None:
        """Back to t = 0 (the static equilibrium), as constructed."""
        self.state = self._copy_state(self._initial_state)
        self.wall_time_s = 0.0
        self._update_shape_load(self.state.window_origin_m)

    @staticmethod
    def _copy_state(st: SimState) -> SimState:
        return SimState(**{f.name: (getattr(st, f.name).copy() if isinstance(getattr(st, f.name), np.ndarray)
                                    else getattr(st, f.name)) for f in fields(SimState)})

    def _alloc_outputs(self, n_steps: int) -> kt.Outputs:
        """Buffers for the samples, field snapshots and probe samples of the next n_steps."""
        done = self.state.steps

        def count(every: int) -> int:
            return (done + n_steps) // every - done // every if every else 0

        n, n_f, n_p = count(self.out_every), count(self.field_every), count(self.probe_every)
        nw = self.n_wheels
        return kt.Outputs(
            t=np.zeros(n), wheel=np.zeros((n, nw, ker.W_FIELDS)), vehicle=np.zeros((n, nw, CHAIN_MAX, 3)),
            obs=np.zeros((n, self._observed.size, 4, 2)), iters=np.zeros(n, dtype=np.int64),
            field_t=np.zeros(n_f), field_origin=np.zeros(n_f), field=np.zeros((n_f, self._field_dofs.size)),
            field_wheel=np.zeros((n_f, nw, 3)), probe_t=np.zeros(n_p), probe=np.zeros((n_p, len(self.probes))))

    def _block(self, out: kt.Outputs, n: int, n_f: int, n_p: int) -> SampleBlock:
        wh, veh, obs = out.wheel[:n], out.vehicle[:n], out.obs[:n]
        fwheel = out.field_wheel[:n_f]
        track_fields = TrackFields(
            node_spacing_m=self.system.element_m, sleeper_spacing_m=self.system.bay_m, time_s=out.field_t[:n_f],
            window_origin_m=out.field_origin[:n_f], state_m=out.field[:n_f], layout=self._field_layout,
            wheel_position_m=fwheel[:, :, 0], wheel_angle_rad=fwheel[:, :, 1],
            contact_normal_force_n=fwheel[:, :, 2])
        return SampleBlock(
            time_s=out.t[:n], contact_normal_force_n=wh[:, :, ker.W_NORMAL],
            contact_tangential_force_n=wh[:, :, ker.W_TANGENTIAL],
            penetration_m=wh[:, :, ker.W_PENETRATION], contact_length_m=wh[:, :, ker.W_CONTACT_LENGTH],
            rail_deflection_m=wh[:, :, ker.W_RAIL_W], rail_velocity_m_s=wh[:, :, ker.W_RAIL_V],
            rail_acceleration_m_s2=wh[:, :, ker.W_RAIL_A], wheel_position_m=wh[:, :, ker.W_X],
            wheel_angle_rad=wh[:, :, ker.W_THETA], wheel_spin_rad_s=wh[:, :, ker.W_OMEGA],
            vehicle_displacement_m=veh[..., 0], vehicle_velocity_m_s=veh[..., 1],
            vehicle_acceleration_m_s2=veh[..., 2], sleeper_displacement_m=obs[:, :, 0, 0],
            sleeper_acceleration_m_s2=obs[:, :, 0, 1], soil_displacement_m=obs[:, :, 1:, 0],
            soil_acceleration_m_s2=obs[:, :, 1:, 1], newton_iterations=out.iters[:n], fields=track_fields,
            probe_time_s=out.probe_t[:n_p], probe_values=out.probe[:n_p])

    # --- inspection ------------------------------------------------------------------------

    def _rail_deflection_now(self) -> np.ndarray:
        st = self.state
        return np.array([ker.rail_field_at(x, self._rail, st.u) for x in st.wheel_x])

    def track_state(self) -> TrackState:
        st, dofs, sys_ = self.state, self.system.dofs, self.system
        first = self._window_sleeper0(st.window_origin_m)
        chain = np.where(dofs.chain >= 0, st.u[np.maximum(dofs.chain, 0)], 0.0)
        normal = np.array([-st.fnl[c] for c in dofs.contact])
        return TrackState(
            time_s=self.time_s, rail_x_m=st.window_origin_m + sys_.element_m * np.arange(dofs.n_nodes),
            rail_deflection_m=sys_.rail_deflection(st.u),
            sleeper_x_m=st.window_origin_m + sys_.bay_m * np.arange(len(dofs.sleeper)),
            sleeper_index=first + np.arange(len(dofs.sleeper)),
            sleeper_displacement_m=st.u[dofs.sleeper].copy(), soil_displacement_m=st.u[dofs.soil].copy(),
            wheel_x_m=st.window_origin_m + st.wheel_x, wheel_angle_rad=st.wheel_theta.copy(),
            vehicle_displacement_m=chain, contact_normal_force_n=normal)

    def summary(self) -> dict:
        """Figures of the run so far (full time resolution, not the output rate)."""
        st = self.state
        sw, sg = st.stats_w, st.stats_g
        t = self.time_s
        open_loss = np.where(sw[:, ker.S_LOSS_START] >= 0, t - sw[:, ker.S_LOSS_START], 0.0)
        longest = np.maximum(sw[:, ker.S_LOSS_LONGEST], open_loss)
        steps = max(st.steps, 1)
        wall = self.wall_time_s
        per_wheel = [{
            "wheel": w,
            "offset_m": float(self.wheel_offset_m[w]),
            "static_wheel_load_n": float(self.static_wheel_load_n[w]),
            "mean_contact_force_n": float(sw[w, ker.S_SUM_F] / steps),
            "peak_contact_force_n": float(sw[w, ker.S_PEAK_F]),
            "peak_contact_force_time_s": float(sw[w, ker.S_PEAK_F_T]),
            "longest_contact_loss_s": float(longest[w]),
            "total_contact_loss_s": float(sw[w, ker.S_LOSS_TOTAL] + open_loss[w]),
            "static_rail_deflection_m": float(self.static_rail_deflection_m[w]),
            "peak_rail_deflection_m": float(max(sw[w, ker.S_PEAK_W], self.static_rail_deflection_m[w])),
        } for w in range(self.n_wheels)]
        lead = per_wheel[0]
        return {
            "scenario": self.scenario.name,
            **{k: v for k, v in lead.items() if k not in ("wheel", "offset_m")},
            "peak_sleeper_acceleration_g": float(sg[ker.G_PEAK_SLEEPER_A] / 9.80665),
            "peak_sleeper_acceleration_time_s": float(sg[ker.G_PEAK_SLEEPER_A_T]),
            "flat_depth_m": self.max_flat_depth_m,
            "newton_iterations_mean": float(sg[ker.G_NEWTON_TOTAL] / steps),
            "newton_iterations_max": int(sg[ker.G_NEWTON_MAX]),
            "newton_tol_m": self.scenario.solver.newton_tol_m,
            "dt_s": self.dt_s,
            "sim_time_s": t,
            "wall_time_s": wall,
            "steps": int(st.steps),
            "real_time_factor": (t / wall) if wall > 0 else 0.0,
            "wheels": per_wheel,
            "dofs": int(self.system.n_dofs),
            "warnings": list(self.accuracy_warnings),
        }
