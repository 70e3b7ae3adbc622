"""Typed, validated parameters of a railsim scenario.

Every physical value is SI. Each numeric field carries its allowed range in its dataclass metadata;
`__post_init__` checks it, so a parameter object that exists is a valid one. Errors name the full
key (``track.pad.stiffness_n_m``) and the range, because users meet them through YAML files and
``--set`` overrides, not through Python.

Defaults are Tab. 1 of Bogdevicius & Zygiene (2014); `docs/model.md` gives the source of every
value the paper leaves open.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal, Optional, Union, get_args, get_origin, get_type_hints

from ..errors import RailsimError


class ParameterError(RailsimError, ValueError):
    """A scenario value is missing, unknown, of the wrong type or outside its allowed range."""


def _rng(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
         doc: str = "", nullable: bool = False) -> dict:
    return {"range": (lo, hi, lo_open), "doc": doc, "nullable": nullable}


def num(default: float | None, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
        doc: str = "", nullable: bool = False) -> Any:
    """A numeric dataclass field with an allowed range [lo, hi] (or (lo, hi] with lo_open);
    `nullable`: None (null) is allowed too (a value the model computes)."""
    return field(default=default, metadata=_rng(lo, hi, lo_open=lo_open, doc=doc, nullable=nullable))


def _range_text(lo, hi, lo_open) -> str:
    left = "(" if lo_open else "["
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    return f"{left}{lo_s}, {hi_s}]"


def _check_fields(obj: Any) -> None:
    """Check every ranged numeric field of a dataclass instance; raise ParameterError on the first bad one."""
    for f in dataclasses.fields(obj):
        spec = f.metadata.get("range")
        if spec is None:
            continue
        value = getattr(obj, f.name)
        if value is None and f.metadata["nullable"]:  # left to the value the model computes
            continue
        values = value if isinstance(value, tuple) else (value,)
        lo, hi, lo_open = spec
        allowed = _range_text(lo, hi, lo_open) + (" or null" if f.metadata["nullable"] else "")
        for v in values:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"{f.name}: {v!r} is not a finite number; allowed range {allowed}")
            bad_lo = lo is not None and (v <= lo if lo_open else v < lo)
            bad_hi = hi is not None and v > hi
            if bad_lo or bad_hi:
                raise ParameterError(f"{f.name}: {v:g} is outside the allowed range {allowed}")


class _Validated:
    def __post_init__(self) -> None:
        _check_fields(self)
        self._check()

    def _check(self) -> None:
        """Cross-field checks of a subclass."""


# --- rail -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Defect(_Validated):
    """A vertical shape along the rail at a world position (used for irregularities and for the
    initial deformation of the rail).

    type: ``dip`` (cosine dip of `depth_m` over `length_m`), ``bump`` (the same upwards),
    ``joint`` (dipped joint: V-shaped dip of `depth_m` over `length_m`, the joint at its centre),
    ``step`` (height change of `depth_m` ramped over `length_m`, positive = rail rises),
    ``corrugation`` (sinusoid of amplitude `depth_m` and wavelength `wavelength_m` over
    `length_m` from `position_m`), ``random`` (roughness drawn from the `spectrum` with `seed`,
    wavelengths `min_wavelength_m` .. `max_wavelength_m`, from `position_m` over `length_m`).
    """

    type: Literal["dip", "bump", "joint", "step", "corrugation", "random"] = "dip"
    position_m: float = num(0.0, -1e6, 1e6, doc="world position of the start (corrugation, random) or centre")
    length_m: float = num(0.1, 0.0, 1e5, lo_open=True)
    depth_m: float = num(0.0, -0.05, 0.05, doc="depth or amplitude")
    wavelength_m: float = num(0.05, 0.005, 10.0)
    spectrum: Literal["german_low", "german_high"] = "german_low"
    seed: int = 0
    min_wavelength_m: float = num(0.01, 0.002, 100.0)
    max_wavelength_m: float = num(3.0, 0.005, 200.0)

    def _check(self) -> None:
        if self.type == "random" and self.min_wavelength_m >= self.max_wavelength_m:
            raise ParameterError("min_wavelength_m: must be below max_wavelength_m")


@dataclass(frozen=True)
class RailParams(_Validated):
    youngs_modulus_pa: float = num(206e9, 1e9, 1e12, doc="E_R")
    poisson_ratio: float = num(0.30, 0.0, 0.49, doc="nu_R")
    density_kg_m3: float = num(7850.0, 100.0, 30000.0, doc="rho_R")
    area_m2: float = num(82.65e-4, 1e-4, 0.1, doc="A_R")
    second_moment_m4: float = num(3.54e-5, 1e-7, 1e-2, doc="J_R")
    beam_theory: Literal["euler_bernoulli", "timoshenko"] = "euler_bernoulli"
    shear_coefficient: float = num(0.4, 0.05, 1.0, doc="Timoshenko shear coefficient (rail: 0.4)")
    axial_force_n: float = num(0.0, -3e6, 3e6, doc="F_x, tension positive")
    head_transverse_radius_m: float = num(0.5, 0.05, 10.0, doc="rail head crown radius (R65: 500 mm)")
    initial_shape: tuple[Defect, ...] = ()


# --- support ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class PadParams(_Validated):
    stiffness_n_m: float = num(140e6, 1e5, 1e10, doc="k_pad")
    damping_n_s_m: float = num(45e3, 0.0, 1e8, doc="C_pad")


@dataclass(frozen=True)
class SoilParams(_Validated):
    """Three soil/ballast masses in a vertical chain under each sleeper (Tab. 1)."""

    masses_kg: tuple[float, float, float] = field(default=(500.0, 300.0, 200.0),
                                                   metadata=_rng(1.0, 1e5, doc="m_s1..m_s3"))
    stiffness_n_m: tuple[float, float, float, float] = field(
        default=(180e6, 170e6, 160e6, 150e6), metadata=_rng(1e4, 1e11, doc="k_s01..k_s34"))
    damping_n_s_m: tuple[float, float, float, float] = field(
        default=(90e3, 70e3, 60e3, 50e3), metadata=_rng(0.0, 1e8, doc="C_s01..C_s34"))
    shear_coupling: bool = True
    shear_stiffness_n_m: tuple[float, float, float] = field(
        default=(15e6, 16e6, 17e6), metadata=_rng(0.0, 1e11, doc="k_s11, k_s22, k_s33"))
    shear_damping_n_s_m: tuple[float, float, float] = field(
        default=(10e3, 13e3, 15e3), metadata=_rng(0.0, 1e8, doc="C_s11, C_s22, C_s33"))


@dataclass(frozen=True)
class GapSleeper(_Validated):
    """A hanging (voided) sleeper: its pad carries load only once the gap has closed."""

    sleeper: int = 0
    gap_m: float = num(1e-3, 0.0, 0.05)


@dataclass(frozen=True)
class TrackParams(_Validated):
    sleeper_spacing_m: float = num(0.5435, 0.2, 2.0, doc="L_p")
    elements_per_bay: int = num(10, 1, 100)
    window_sleepers: int = num(40, 8, 2000, doc="sleepers in the moving track window")
    reduction: Literal["none", "craig_bampton"] = "craig_bampton"
    full_bays: int = num(1, 1, 1000, doc="bays kept as full FE on each side of a wheel's bay")
    bay_modes: int = num(2, 1, 200, doc="fixed-interface modes per reduced bay")
    end_layer_bays: int = num(3, 0, 1000, doc="bays at each window end with rail damping C = beta K")
    end_layer_damping_s: float = num(1e-5, 0.0, 1e-3, doc="beta of the end layers' rail damping")
    sleeper_mass_kg: float = num(265.0, 1.0, 5000.0, doc="m_sl")
    pad: PadParams = PadParams()
    soil: SoilParams = SoilParams()
    gap_sleepers: tuple[GapSleeper, ...] = ()
    irregularities: tuple[Defect, ...] = ()

    def _check(self) -> None:
        for name in ("elements_per_bay", "window_sleepers", "full_bays", "bay_modes", "end_layer_bays"):
            if not isinstance(getattr(self, name), int):
                raise ParameterError(f"{name}: must be a whole number")
        interior = 2 * (self.elements_per_bay - 1)
        if self.reduction == "craig_bampton" and self.bay_modes > interior:
            raise ParameterError(f"bay_modes: {self.bay_modes} exceeds the {interior} interior DOFs of a bay; "
                                 f"allowed range [1, {interior}] (2 * (elements_per_bay - 1))")
        seen = set()
        for g in self.gap_sleepers:
            if g.sleeper in seen:
                raise ParameterError(f"gap_sleepers: sleeper {g.sleeper} is listed twice")
            seen.add(g.sleeper)


# --- vehicle and wheel ------------------------------------------------------------------------

@dataclass(frozen=True)
class VehicleParams(_Validated):
    """The 1/8-car chain of Tab. 1: car body - bogie - wheelset - contact mass - rail."""

    speed_kmh: float = num(100.0, 0.0, 500.0, lo_open=True)
    car_body_mass_kg: float = num(8743.0, 0.0, 1e5, doc="m_bg4 (1/8 car body)")
    bogie_mass_kg: float = num(700.0, 1.0, 1e5, doc="m_bg3 (1/4 bogie)")
    wheelset_mass_kg: float = num(640.0, 1.0, 1e5, doc="m_bg2 (1/2 wheelset)")
    contact_mass_kg: float = num(110.7, 0.0, 1e4, doc="m_bg1; 0 puts the wheelset in contact")
    secondary_stiffness_n_m: float = num(2.55e6, 1e3, 1e10, doc="k_bg34")
    secondary_damping_n_s_m: float = num(10e3, 0.0, 1e8, doc="C_bg4")
    primary_stiffness_n_m: float = num(6.5e6, 1e3, 1e10, doc="k_bg23")
    primary_damping_n_s_m: float = num(100e3, 0.0, 1e8, doc="C_bg3")
    wheel_stiffness_n_m: float = num(56e6, 1e3, 1e11, doc="k_bg12")
    wheel_damping_n_s_m: float = num(50e3, 0.0, 1e8, doc="C_bg2")
    wheel_spin_inertia_kg_m2: float = num(35.0, 0.1, 1e4, doc="polar inertia per wheel")
    start_position_m: float = num(0.0, -1e6, 1e6, doc="world x of the wheel at t = 0")

    @property
    def speed_m_s(self) -> float:
        return self.speed_kmh / 3.6

    @property
    def masses_kg(self) -> tuple[float, ...]:
        """Chain masses from the top (car body) down to the body in contact."""
        chain = (self.car_body_mass_kg, self.bogie_mass_kg, self.wheelset_mass_kg)
        return chain + ((self.contact_mass_kg,) if self.contact_mass_kg > 0 else ())


FLAT_DEPTH_MAX_M = 0.02
FLAT_LENGTH_PER_RADIUS = 1.5  # a flat's length must stay below this times the wheel radius


@dataclass(frozen=True)
class Flat(_Validated):
    """A wheel flat. ``sharp``: a chord of `length_m` (new flat, depth R - sqrt(R^2 - L^2/4)).
    ``rounded``: a worn flat, a cosine-shaped recess of `length_m` along the tread whose depth is
    `depth_m`, or the chord depth of the same length where `depth_m` is 0."""

    length_m: float = num(0.1, 0.0, 0.5, lo_open=True)
    angle_deg: float = num(0.0, -360.0, 360.0, doc="body angle of the flat centre")
    shape: Literal["sharp", "rounded"] = "sharp"
    depth_m: float = num(0.0, 0.0, FLAT_DEPTH_MAX_M)


def flat_length_max_m(radius_m: float) -> float:
    """The longest flat a wheel of this radius takes: Flat.length_m's range, and below 1.5 R."""
    top = next(f for f in dataclasses.fields(Flat) if f.name == "length_m").metadata["range"][1]
    return min(top, FLAT_LENGTH_PER_RADIUS * radius_m * (1 - 1e-9))


@dataclass(frozen=True)
class WheelParams(_Validated):
    radius_m: float = num(0.495, 0.2, 1.0, doc="R_W")
    youngs_modulus_pa: float = num(210e9, 1e9, 1e12, doc="E_W")
    poisson_ratio: float = num(0.30, 0.0, 0.49, doc="nu_W")
    harmonics: int = num(1024, 1, 8192, doc="Fourier harmonics of R(phi)")
    flats: tuple[Flat, ...] = (Flat(),)
    first_flat_contact_time_s: float = num(0.08302, 0.0, 1e6,
                                           doc="time the first flat's leading edge reaches the rail")

    def _check(self) -> None:
        if not isinstance(self.harmonics, int):
            raise ParameterError("harmonics: must be a whole number")
        for f in self.flats:
            if f.length_m >= FLAT_LENGTH_PER_RADIUS * self.radius_m:
                raise ParameterError(f"flats.length_m: {f.length_m:g} must be below 1.5 * radius_m")


@dataclass(frozen=True)
class TrainWheel(_Validated):
    """What differs on one wheel of a bogie, wagon or train (wheels counted from the front, 0 first)."""

    index: int = 0
    flats: tuple[Flat, ...] = ()
    first_flat_contact_time_s: float = num(-1.0, -1.0, 1e6, doc="-1: wheel.first_flat_contact_time_s")
    extra_load_n: float = num(0.0, -5e4, 5e5, doc="static force on the wheelset, down positive")


SEED_MAX = 2**63 - 1


def _check_whole(obj: Any, *names: str) -> None:
    for name in names:
        if not isinstance(getattr(obj, name), int):
            raise ParameterError(f"{name}: must be a whole number")


@dataclass(frozen=True)
class Distribution(_Validated):
    """A quantity drawn at random: ``fixed`` (always `value`), ``uniform`` on [`low`, `high`],
    ``lognormal`` with `median` and log-standard deviation `sigma`, truncated to [`low`, `high`].
    `low`, `high`: null is the quantity's own allowed bound. What range a quantity allows is
    checked where it is used (`check_within`), since it may depend on other parameters."""

    distribution: Literal["fixed", "uniform", "lognormal"] = "fixed"
    value: float = num(0.0)
    low: Optional[float] = num(None, nullable=True)
    high: Optional[float] = num(None, nullable=True)
    median: float = num(1.0, 0.0, None, lo_open=True)
    sigma: float = num(0.5, 0.0, 10.0)

    def bounds(self, lo: float, hi: float) -> tuple[float, float]:
        """[low, high] with nulls replaced by the quantity's range [lo, hi]."""
        return (lo if self.low is None else self.low), (hi if self.high is None else self.high)

    def check_within(self, key: str, lo: float, hi: float, lo_open: bool = False) -> None:
        """Every value this distribution can give lies in the quantity's range, and it can be sampled."""
        allowed = _range_text(lo, hi, lo_open)
        used = {"fixed": ("value",), "uniform": ("low", "high"), "lognormal": ("low", "high", "median")}
        low, high = self.bounds(lo, hi)
        for name in used[self.distribution]:
            v = {"low": low, "high": high}.get(name, getattr(self, name))
            # A lognormal never takes its lower truncation bound: there lo itself is allowed.
            closed = not lo_open or (self.distribution == "lognormal" and name == "low")
            if (v < lo if closed else v <= lo) or v > hi:
                raise ParameterError(f"{key}.{name}: {v:g} is outside the allowed range {allowed}")
        if self.distribution != "fixed" and low > high:
            raise ParameterError(f"{key}.low: {low:g} must not exceed {key}.high ({high:g})")
        if self.distribution == "lognormal" and self.lognormal_mass(low, high) < 1e-9:
            raise ParameterError(f"{key}: a lognormal of median {self.median:g}, sigma {self.sigma:g} has "
                                 f"almost no probability in [{low:g}, {high:g}]; cannot be sampled")

    def lognormal_cdf(self, x: float) -> float:
        if x <= 0.0:
            return 0.0
        if self.sigma == 0.0:
            return 1.0 if x >= self.median else 0.0
        return 0.5 * (1.0 + math.erf(math.log(x / self.median) / (self.sigma * math.sqrt(2.0))))

    def lognormal_mass(self, low: float, high: float) -> float:
        """Probability of [low, high] (a point mass at the median where sigma is 0)."""
        if self.sigma == 0.0:
            return 1.0 if low <= self.median <= high else 0.0
        return self.lognormal_cdf(high) - self.lognormal_cdf(low)


@dataclass(frozen=True)
class WheelFlatDraw(_Validated):
    """Flats drawn for a whole train: round(`share_flat` x wheels) wheels, chosen at random, get
    `flats_per_wheel` flats each, of a length from `length_m`, rounded (worn) with probability
    `share_rounded` else sharp, a rounded flat's depth from `depth_m` (null: the chord depth of its
    length, as wheel.py takes a rounded flat of depth 0), and a uniformly random angle."""

    seed: int = num(0, 0, SEED_MAX)
    share_flat: float = num(0.04, 0.0, 1.0, doc="share of the wheels that have flats")
    flats_per_wheel: int = num(1, 1, 8)
    length_m: Distribution = Distribution(distribution="lognormal", median=0.05, sigma=0.5,
                                          low=0.02, high=0.15)
    share_rounded: float = num(0.0, 0.0, 1.0, doc="share of the drawn flats that are rounded")
    depth_m: Optional[Distribution] = None

    def _check(self) -> None:
        _check_whole(self, "seed", "flats_per_wheel")


@dataclass(frozen=True)
class LoadDraw(_Validated):
    """Payloads drawn per wagon (kg, the whole wagon's, on top of its car body mass)."""

    seed: int = num(0, 0, SEED_MAX)
    payload_kg: Distribution = Distribution(distribution="uniform", low=0.0, high=60000.0)

    def _check(self) -> None:
        _check_whole(self, "seed")


PAYLOAD_MAX_KG = 2e5


@dataclass(frozen=True)
class WagonPayload(_Validated):
    """The payload of one wagon (wagons counted from the front, 0 first): mass added to its car
    body, shared out per rail as the car body is (1/8 of it per wheel's chain)."""

    wagon: int = 0
    payload_kg: float = num(0.0, 0.0, PAYLOAD_MAX_KG)


@dataclass(frozen=True)
class TrainParams(_Validated):
    """Several wheels on the rail. ``single``: the paper's 1/8-car chain, one wheel. ``bogie``: two
    wheelsets under a pitching bogie frame carrying a quarter car body. ``wagon``: a four-axle wagon
    (pitching car body on two pitching bogies). ``train``: `wagons` such wagons in a row. The
    masses and springs are Tab. 1's, shared out per rail as in the 1/8-car model (docs/model.md).
    Flats: the leading wheel's are `wheel.flats`, or, with `wheel_flats`, every wheel's are drawn
    (`wheel.flats` is then unused); `wheels` override any wheel after that (wheel 0 too). Loads:
    `payloads` per wagon (mass on the car body), drawn with `loads`, each wagon's explicit entry
    winning; `wheels[].extra_load_n` adds a massless static force on one wheelset."""

    layout: Literal["single", "bogie", "wagon", "train"] = "single"
    wagons: int = num(1, 1, 150)
    axle_spacing_m: float = num(1.85, 1.0, 4.0, doc="wheelbase of a bogie (18-100 bogie: 1.85 m)")
    bogie_spacing_m: float = num(8.65, 2.0, 30.0, doc="bogie pivot spacing (4-axle gondola: 8.65 m)")
    wagon_length_m: float = num(13.92, 5.0, 40.0, doc="length over couplers (4-axle gondola: 13.92 m)")
    wheels: tuple[TrainWheel, ...] = ()
    wheel_flats: Optional[WheelFlatDraw] = None
    payloads: tuple[WagonPayload, ...] = ()
    loads: Optional[LoadDraw] = None

    def _check(self) -> None:
        if not isinstance(self.wagons, int):
            raise ParameterError("wagons: must be a whole number")
        if self.loads is not None:
            self.loads.payload_kg.check_within("loads.payload_kg", 0.0, PAYLOAD_MAX_KG)
        seen_wagons = set()
        for p in self.payloads:
            if not 0 <= p.wagon < self.n_wagons:
                raise ParameterError(f"payloads.wagon: {p.wagon} is outside the allowed range "
                                     f"[0, {self.n_wagons - 1}] for layout {self.layout}")
            if p.wagon in seen_wagons:
                raise ParameterError(f"payloads: wagon {p.wagon} is listed twice")
            seen_wagons.add(p.wagon)
        if self.bogie_spacing_m <= self.axle_spacing_m:
            raise ParameterError("bogie_spacing_m: must exceed axle_spacing_m")
        if self.wagon_length_m <= self.bogie_spacing_m + self.axle_spacing_m:
            raise ParameterError("wagon_length_m: must exceed bogie_spacing_m + axle_spacing_m")
        seen = set()
        for w in self.wheels:
            if w.index in seen:
                raise ParameterError(f"wheels: wheel {w.index} is listed twice")
            seen.add(w.index)

    @property
    def n_wheels(self) -> int:
        return {"single": 1, "bogie": 2, "wagon": 4, "train": 4 * self.wagons}[self.layout]

    @property
    def n_wagons(self) -> int:
        """Car bodies: one for the single, bogie and wagon layouts (a share of one car)."""
        return self.wagons if self.layout == "train" else 1


# --- contact, solver, output ------------------------------------------------------------------

@dataclass(frozen=True)
class ContactParams(_Validated):
    """``model``: ``sections`` (1 mm Winkler sections over the real tread, docs/model.md) or
    ``point`` (one Hertz spring at the rigid wheel's lowest point, the flat entering as the wheel
    centre's trajectory; ``point_geometry`` says whether that trajectory is the cut geometry's,
    ``exact``, or the truncated Fourier series', ``series``). ``hertz_constant_n_m1p5``: K_H of
    both models; null computes it from the wheel and rail-head radii. ``sections_rail``: ``own``,
    each section reads (and loads) the rail at its own place; ``lowest_point``, all of them at
    the rigid wheel's lowest point, as the point model does (a diagnostic: docs/validation.md,
    the point and sectional models step by step)."""

    model: Literal["sections", "point"] = "sections"
    point_geometry: Literal["exact", "series"] = "exact"
    sections_rail: Literal["own", "lowest_point"] = "own"
    hertz_constant_n_m1p5: Optional[float] = num(None, 0.0, None, lo_open=True, nullable=True,
                                                  doc="K_H [N/m^1.5]; null: Hertz for the radii")
    restitution: float = num(0.65, 0.0, 1.0, lo_open=True, doc="e")
    max_penetration_velocity_m_s: float = num(10.0, 0.01, 1e3, doc="delta_dot_max")
    linear_damping_n_s_m: float = num(44.2e3, 0.0, 1e8, doc="C_bg1, linear contact damping")
    friction_coefficient: float = num(0.3, 0.0, 2.0, doc="mu")
    creep_saturation: float = num(2e-3, 1e-5, 0.5, doc="creepage at which friction saturates")
    section_length_m: float = num(1e-3, 1e-5, 0.01, doc="length of one contact section")


@dataclass(frozen=True)
class SolverParams(_Validated):
    dt_s: float = num(1e-6, 1e-8, 1e-3)
    duration_s: float = num(0.12, 0.0, 1e7)
    hht_alpha: float = num(-0.05, -1.0 / 3.0, 0.0, doc="HHT-alpha; 0 is the trapezoidal rule")
    newton_tol_m: float = num(1e-11, 1e-16, 1e-6)
    newton_max_iter: int = num(30, 1, 1000)
    # The state at t = 0: static, the equilibrium at rest (the paper's start, that of every
    # validated single run); rolling, the equilibrium moving with the wheels at speed, which sends
    # no start transient through the track (a passage's wheel groups start this way: their starts
    # are inside the passage; docs/validation.md, "A round group's start").
    initial_state: Literal["static", "rolling"] = "static"


@dataclass(frozen=True)
class OutputParams(_Validated):
    rate_hz: float = num(10000.0, 1.0, 1e8, doc="sample rate of the output blocks")
    field_rate_hz: float = num(2000.0, 0.0, 1e8, doc="rate of whole-track snapshots; 0: none")
    observed_sleepers: tuple[int, ...] = ()  # world sleeper indices; empty: nearest the first impact


@dataclass(frozen=True)
class Scenario(_Validated):
    name: str = "paper_2014"
    gravity_m_s2: float = num(9.81, 0.0, 100.0)
    rail: RailParams = RailParams()
    track: TrackParams = TrackParams()
    vehicle: VehicleParams = VehicleParams()
    wheel: WheelParams = WheelParams()
    train: TrainParams = TrainParams()
    contact: ContactParams = ContactParams()
    solver: SolverParams = SolverParams()
    output: OutputParams = OutputParams()

    def _check(self) -> None:
        for w in self.train.wheels:
            if not 0 <= w.index < self.train.n_wheels:
                raise ParameterError(f"train.wheels.index: {w.index} is outside the allowed range "
                                     f"[0, {self.train.n_wheels - 1}] for layout {self.train.layout}")
        draw = self.train.wheel_flats
        if draw is not None:
            draw.length_m.check_within("train.wheel_flats.length_m", 0.0, flat_length_max_m(self.wheel.radius_m),
                                       lo_open=True)
            if draw.depth_m is not None:
                draw.depth_m.check_within("train.wheel_flats.depth_m", 0.0, FLAT_DEPTH_MAX_M)
        top = 1.0 / self.solver.dt_s
        for name in ("rate_hz", "field_rate_hz"):
            rate = getattr(self.output, name)
            if rate > top * (1 + 1e-9):
                raise ParameterError(f"output.{name}: {rate:g} exceeds 1 / solver.dt_s; "
                                     f"allowed range [{0 if name == 'field_rate_hz' else 1}, {top:g}]")


# --- building from plain data (YAML) ----------------------------------------------------------

def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, key: str) -> Any:
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ParameterError(f"{key}: expected a mapping, got {value!r}")
        return from_dict(tp, value, key)
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ParameterError(f"{key}: expected a list of {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ParameterError(f"{key}: {value!r} is not one of {', '.join(map(str, allowed))}")
        return value
    if origin is Union:
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) != 1 or len(get_args(tp)) != 2:
            raise TypeError(f"unsupported union type at {key}")
        return None if value is None else _convert(value, args[0], key)
    if tp is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not (isinstance(value, int) or
                                           (isinstance(value, float) and value.is_integer())):
            raise ParameterError(f"{key}: expected a whole number, got {value!r}")
        return int(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ParameterError(f"{key}: expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported type {_type_name(tp)} at {key}")


def from_dict(cls: type, data: dict, prefix: str = "") -> Any:
    """Build dataclass `cls` from nested plain data, naming the full key in every error."""
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ParameterError(f"{where}{unknown[0]}: unknown key; known keys: {', '.join(sorted(names))}")
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        kwargs[name] = _convert(value, hints[name], key)
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        raise ParameterError(f"{prefix}.{exc}" if prefix else str(exc)) from None


def to_dict(obj: Any) -> Any:
    """Plain nested data (dicts, lists, numbers, strings) of a parameter object, for YAML/JSON."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple):
        return [to_dict(v) for v in obj]
    return obj
