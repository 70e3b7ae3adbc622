"""How a train's passage over a wayside site is cut into independently simulated wheel groups.

A group's core is `wagons_per_group` whole wagons; it is simulated together with its neighbours
(`context_wagons` whole wagons on each side, where they exist), so the interaction across each
coupling (end axles 3.42 m apart at the defaults: an impact's waves change the neighbour's
contact force, and the neighbour's bowl the impact) is in the group's own contact forces; near a
flat the context reaches `FLAT_REACH_WAGONS` wagons, as far as an impact's waves still change
contact forces. Whole wagons: couplers carry no vertical force, while the car body couples the two bogies of a wagon (a
bogie cut out of its wagon would carry a different load). Only the core's contact forces drive the
group's share of the site's probes: a linear state of the track stepped alongside
(`Simulation(probe_wheels=...)`), so the shares of all groups add up to the track's response to
every wheel (`docs/validation.md`, "Decomposed passage versus the coupled train").

Each group runs from its core's leading wheel `influence_m` before the site's first probe until
its core's last wheel is `influence_m` past the last probe, a length of its own: a group with a
flat among its simulated wheels (core or context) takes how far an impact's rail waves still
reach the site (`impact_influence_length_m`, measured); a group of round wheels only the static
decay, sqrt(2) exp(-beta x) (deflection, pad force; shear exp(-beta x)), beta = (k / (4 E I
L_p))^(1/4) with k the sleeper's support stiffness (`influence_length_m`), so a long train's cost
follows its flat wheels. A user's `influence_m` is one length for every group.
A group's window is made long enough to hold the site over its whole run, and moves when the
train's leading wheel passes a sleeper (`window_phase_m`), so its full-FE bays around the wheels
are where the coupled train's are. Its time offset in the
passage is whole steps (a multiple of probe_every), so its probe samples fall on the passage's
sample grid. A flat's angle at a group's start is the train wheel's rigid-rolling angle then
(V / R from t = 0): with friction the coupled train's wheels slip at each impact, which a group
started later does not repeat.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..sim import ParameterError, Scenario
from ..sim.params import TrackParams, TrainWheel, WagonPayload, WheelParams
from ..sim.probes import RAIL_KINDS, Probe
from ..sim.simulation import wheel_params
from ..sim.train_wheels import wagon_payloads_kg
from ..sim.vehicle import build_vehicle
from ..sim.wheel import initial_rotation_rad

DEFAULT_TOLERANCE = 1e-3
WAGON_WHEELS = 4
# How far a flat's impact still reaches the site (docs/validation.md, "Decomposed passage versus the
# coupled train"). On Tab. 1's track, whose rail has no damping of its own, an impact's waves decay
# slowly: on the rail-foot acceleration about e-fold per 10 m (influence study), on the cribs' load
# about e-fold per 60 m ("Ten wagons": when a flat group ends, the waves it takes with it are
# 0.89 % of crib 5's peak at 40 m and 0.70 % at 55 m; a round wheel crossing the site then reads
# 1.27 % and 1.12 % high). 55 m is a compromise of accuracy and cost, not a length beyond which
# nothing is missed; a track with other damping needs its own measurement.
IMPACT_INFLUENCE_M = 55.0
MAX_INFLUENCE_M = 200.0
MAX_CONTEXT_WAGONS = 10
# Impacts couple wagons this far apart: a group also simulates every wagon with a flat within this
# many wagons of its core (and the wagons between), and a group whose core has a flat every wagon
# within it. An impact's rail waves still change the contact forces of round wheels two wagons
# away, and those wheels the waves that reach the site (docs/validation.md, "Round groups beyond
# the flats' context": with one context wagon, flats on wagon 0's end axle put crib 5's load 1.3 %
# off as wagon 2 crosses the site). Round wagons farther away keep the plain context and the
# static decay's influence length.
FLAT_REACH_WAGONS = 2
# A group does not start with a flat this close to contact (beyond the flat's half angle): its
# static equilibrium would have to be found on the flat, where the core's Newton does not converge.
FLAT_CLEARANCE_RAD = 0.05


def support_stiffness_n_m(track: TrackParams) -> float:
    """Static vertical stiffness of one sleeper's support: pad and the soil chain in series
    (the shear coupling between neighbouring columns carries no load when they move together)."""
    springs = (track.pad.stiffness_n_m, *track.soil.stiffness_n_m)
    return 1.0 / sum(1.0 / k for k in springs)


def decay_length_m(sc: Scenario) -> float:
    """1 / beta of the rail on its sleepers taken as an elastic foundation."""
    foundation_n_m2 = support_stiffness_n_m(sc.track) / sc.track.sleeper_spacing_m
    ei = sc.rail.youngs_modulus_pa * sc.rail.second_moment_m4
    return (4.0 * ei / foundation_n_m2) ** 0.25


def influence_length_m(sc: Scenario, tolerance: float = DEFAULT_TOLERANCE) -> float:
    """Distance beyond which a wheel's static contribution is below `tolerance` of its peak."""
    if not 0.0 < tolerance < 1.0:
        raise ParameterError(f"passage tolerance: {tolerance!r} is outside the allowed range (0, 1)")
    return decay_length_m(sc) * math.log(math.sqrt(2.0) / tolerance)


def wheels_influence_length_m(sc: Scenario, wheels: list[WheelParams]) -> float:
    """The influence length of a simulation of these wheels: the impacts' reach if one of them has
    a flat, else the static decay's (`influence_length_m`)."""
    static = influence_length_m(sc)
    return max(static, IMPACT_INFLUENCE_M) if any(w.flats for w in wheels) else static


def impact_influence_length_m(sc: Scenario) -> float:
    """The longest default influence length of the train's groups: the impacts' reach when a
    wheel of the train has a flat, else the static decay's."""
    return wheels_influence_length_m(sc, wheel_params(sc))


def site_extent_m(probes: tuple[Probe, ...], sleeper_spacing_m: float) -> tuple[float, float]:
    """World x of the first and the last probe."""
    if not probes:
        raise ParameterError("instruments: the list is empty; give at least one instrument")
    x = [p.x_m if p.kind in RAIL_KINDS else p.sleeper * sleeper_spacing_m for p in probes]
    return min(x), max(x)


@dataclass(frozen=True)
class WheelGroup:
    """One independently simulated group: its core's wheels (`wheels`, train numbering; offsets
    and static loads of those), where its simulation starts in the passage (`start_step`, its own
    step 0), how long it runs (its core's wheels `influence_m` before the site to `influence_m`
    past it), and what it simulates (core and context wagons)."""

    index: int
    wheels: tuple[int, ...]
    wheel_offset_m: np.ndarray  # offsets in the train (<= 0), like Simulation.wheel_offset_m
    static_wheel_load_n: np.ndarray
    start_step: int
    n_steps: int
    scenario: Scenario  # the group's wagons (context ones too): start position, flats, phases and loads
    influence_m: float  # the impacts' reach if a simulated wheel has a flat, else the static decay's
    simulated_wheels: tuple[int, ...] = ()  # train numbers of the scenario's wheels, in its order
    probe_wheels: tuple[int, ...] | None = None  # the core's wheels in the scenario (None: it has no context)
    window_phase_m: float = 0.0  # Simulation(window_phase_m=...): the train's window shifts and full bays

    @property
    def end_step(self) -> int:
        return self.start_step + self.n_steps


@dataclass(frozen=True)
class PassagePlan:
    scenario: Scenario  # the whole train
    groups: tuple[WheelGroup, ...]
    site_m: tuple[float, float]
    n_wheels: int

    @property
    def influence_m(self) -> float:
        """The longest of the groups' influence lengths."""
        return max(g.influence_m for g in self.groups)

    @property
    def end_step(self) -> int:
        """The passage's last step: every group has left the site's influence (the last group
        need not be the last to leave: a round one behind a flat one has the shorter reach)."""
        return max(g.end_step for g in self.groups)

    @property
    def wheel_offset_m(self) -> np.ndarray:
        return np.concatenate([g.wheel_offset_m for g in self.groups])

    @property
    def static_wheel_load_n(self) -> np.ndarray:
        return np.concatenate([g.static_wheel_load_n for g in self.groups])


def _extra_load_n(sc: Scenario) -> dict[int, float]:
    return {w.index: w.extra_load_n for w in sc.train.wheels if w.extra_load_n}


def _local_flat_time_s(w: WheelParams, start_s: float, speed_m_s: float) -> float:
    """The group's first-flat time for the wheel angle the train's wheel has at start_s (rolling
    at V / R from t = 0): the train's time less start_s, plus whole revolutions to stay >= 0."""
    t = w.first_flat_contact_time_s - start_s
    if t >= 0.0 or not w.flats:
        return max(t, 0.0)
    revolution_s = 2.0 * math.pi * w.radius_m / speed_m_s
    return t + math.ceil(-t / revolution_s) * revolution_s


def _flat_at_contact(wheels: list[WheelParams], indices: range, start_s: float, speed_m_s: float) -> bool:
    """Whether a flat of these wheels is at (or near) the rail at start_s, rolling at V / R from t = 0."""
    for i in indices:
        w = wheels[i]
        theta = initial_rotation_rad(w, speed_m_s) + speed_m_s / w.radius_m * start_s
        for f in w.flats:
            off = (theta - math.radians(f.angle_deg) + math.pi) % (2.0 * math.pi) - math.pi
            if abs(off) < f.length_m / (2.0 * w.radius_m) + FLAT_CLEARANCE_RAD:
                return True
    return False


def _group_scenario(sc: Scenario, wagons: int, wheels: list[WheelParams], indices: range,
                    start_m: float, start_s: float, window_sleepers: int) -> Scenario:
    extra = _extra_load_n(sc)
    speed = sc.vehicle.speed_m_s
    own = tuple(TrainWheel(index=j, flats=wheels[i].flats,
                           first_flat_contact_time_s=_local_flat_time_s(wheels[i], start_s, speed),
                           extra_load_n=extra.get(i, 0.0))
                for j, i in enumerate(indices))
    first_wagon = indices[0] // 4
    payloads = tuple(WagonPayload(wagon=k, payload_kg=float(kg))  # its own wagons' payloads, drawn or given
                     for k, kg in enumerate(wagon_payloads_kg(sc.train)[first_wagon:first_wagon + wagons]))
    return dataclasses.replace(
        sc, name=f"{sc.name}_wheels_{indices[0]}-{indices[-1]}",
        train=dataclasses.replace(sc.train, layout="train", wagons=wagons, wheels=own, payloads=payloads, loads=None),
        wheel=dataclasses.replace(sc.wheel, flats=()),
        vehicle=dataclasses.replace(sc.vehicle, start_position_m=start_m),
        track=dataclasses.replace(sc.track, window_sleepers=window_sleepers),
        # A group's start is inside the passage: it must not send a start transient to the site.
        solver=dataclasses.replace(sc.solver, initial_state="rolling"),
        output=dataclasses.replace(sc.output, field_rate_hz=0.0))


def _window_reach_m(sc: Scenario) -> float:
    """How far the moving window reaches ahead of the leading wheel and behind the last one."""
    return (sc.track.window_sleepers // 2) * sc.track.sleeper_spacing_m


def _window_sleepers_for(sc: Scenario, reach_m: float) -> int:
    """The scenario's window, made long enough to reach reach_m ahead of and behind the wheels."""
    return max(sc.track.window_sleepers, 2 * math.ceil(reach_m / sc.track.sleeper_spacing_m) + 1)


def _start_step(sc: Scenario, wheels: list[WheelParams], simulated: range, lead_m: float, site: tuple[float, float],
                influence: float, probe_every: int) -> int:
    """The group's first step: its core's leading wheel (at lead_m in the train) `influence` before
    the site, on the probe grid, earlier while a simulated wheel's flat would be at the rail."""
    dt, speed, x0 = sc.solver.dt_s, sc.vehicle.speed_m_s, sc.vehicle.start_position_m
    start = max(0, math.floor((site[0] - influence - x0 - lead_m) / speed / dt))
    start -= start % probe_every
    back = probe_every * math.ceil(FLAT_CLEARANCE_RAD * sc.wheel.radius_m / speed / dt / probe_every)
    while start > 0 and _flat_at_contact(wheels, simulated, start * dt, speed):
        start = max(0, start - back)  # earlier: a longer lead-in, never a shorter one
    return start


def plan_passage(sc: Scenario, probes: tuple[Probe, ...], probe_every: int = 1, wagons_per_group: int = 1,
                 influence_m: float | None = None, context_wagons: int = 1,
                 flat_reach_wagons: int = FLAT_REACH_WAGONS) -> PassagePlan:
    """Cut the train of `sc` (layout `train` or `wagon`) into groups of whole wagons, in train order.

    Each group's core (`wagons_per_group` wagons) is simulated with up to `context_wagons` wagons
    on each side as context, with every wagon within `flat_reach_wagons` of the core that has a
    flat, and with every wagon within that reach if the core has a flat: their wheels load the
    track the core's wheels run on, but only the core's contact forces drive the group's share of
    the probes (`Simulation(probe_wheels=...)`)."""
    if sc.train.layout not in ("train", "wagon"):
        raise ParameterError(f"train.layout: {sc.train.layout!r}; a passage needs 'train' or 'wagon'")
    n_wagons = sc.train.wagons if sc.train.layout == "train" else 1
    if not isinstance(wagons_per_group, int) or not 1 <= wagons_per_group <= n_wagons:
        raise ParameterError(f"wagons_per_group: {wagons_per_group!r} is outside the allowed range [1, {n_wagons}]")
    _check_wagons("context_wagons", context_wagons)
    _check_wagons("flat_reach_wagons", flat_reach_wagons)
    if sc.track.gap_sleepers:
        raise ParameterError("track.gap_sleepers: hanging sleepers make the track nonlinear, so a passage "
                             "cannot be superposed from groups; allowed: []")
    if influence_m is not None and not 0.0 < influence_m <= MAX_INFLUENCE_M:
        raise ParameterError(f"passage influence_m: {influence_m:.3g} m is outside the allowed range (0, {MAX_INFLUENCE_M:g}]")
    site = site_extent_m(probes, sc.track.sleeper_spacing_m)
    wheels = wheel_params(sc)
    flat_wagons = sorted({i // WAGON_WHEELS for i, w in enumerate(wheels) if w.flats})
    groups = []
    for g, first_wagon in enumerate(range(0, n_wagons, wagons_per_group)):
        core = range(first_wagon, min(first_wagon + wagons_per_group, n_wagons))
        simulated = _simulated_wagons(core, n_wagons, context_wagons, flat_wagons, flat_reach_wagons)
        groups.append(_group(sc, g, core, simulated, wheels, site, influence_m, probe_every))
    return PassagePlan(sc, tuple(groups), site, len(wheels))


def _check_wagons(name: str, value) -> None:
    if not isinstance(value, int) or not 0 <= value <= MAX_CONTEXT_WAGONS:
        raise ParameterError(f"{name}: {value!r} is outside the allowed range [0, {MAX_CONTEXT_WAGONS}]")


def _simulated_wagons(core: range, n_wagons: int, context_wagons: int, flat_wagons: list[int],
                      flat_reach_wagons: int) -> range:
    """The core with `context_wagons` on each side, widened to every flat wagon within
    `flat_reach_wagons` of the core and, if the core has a flat, to every wagon within that reach
    (the train's ends bound all)."""
    reach = max(context_wagons, flat_reach_wagons)
    if any(k in core for k in flat_wagons):
        return range(max(0, core[0] - reach), min(n_wagons, core[-1] + reach + 1))
    lo, hi = core[0] - context_wagons, core[-1] + context_wagons
    near = [k for k in flat_wagons if core[0] - flat_reach_wagons <= k <= core[-1] + flat_reach_wagons]
    if near:
        lo, hi = min(lo, near[0]), max(hi, near[-1])
    return range(max(0, lo), min(n_wagons, hi + 1))


def _group(sc: Scenario, index: int, core: range, simulated: range, wheels: list[WheelParams],
           site: tuple[float, float], influence_m: float | None, probe_every: int) -> WheelGroup:
    """One group: the wagons `simulated` (train numbers), of which `core` are the group's own, run
    over its influence length before and past the site (`influence_m`, else its wheels' own), in a
    window that holds the site from there."""
    dt, speed, x0 = sc.solver.dt_s, sc.vehicle.speed_m_s, sc.vehicle.start_position_m
    per_wagon, wagon_m = WAGON_WHEELS, sc.train.wagon_length_m
    sim_wheels = range(simulated[0] * per_wagon, (simulated[-1] + 1) * per_wagon)
    own = range((core[0] - simulated[0]) * per_wagon, (core[-1] + 1 - simulated[0]) * per_wagon)
    influence = (wheels_influence_length_m(sc, [wheels[i] for i in sim_wheels]) if influence_m is None
                 else float(influence_m))
    window = _window_sleepers_for(sc, influence + site[1] - site[0])
    first_m = -simulated[0] * wagon_m
    probe = dataclasses.replace(sc, train=dataclasses.replace(sc.train, layout="train", wagons=len(simulated),
                                                              wheels=(), payloads=(), loads=None))
    offsets = first_m + build_vehicle(probe).wheel_offset_m  # of the simulated wheels in the train
    start = _start_step(sc, wheels, sim_wheels, offsets[own[0]], site, influence, probe_every)
    end = max(start, math.ceil((site[1] + influence - x0 - offsets[own[-1]]) / speed / dt))
    start_s = start * dt
    scenario = _group_scenario(sc, len(simulated), wheels, sim_wheels, x0 + first_m + speed * start_s, start_s,
                               window)
    core_wheels = tuple(sim_wheels[j] for j in own)
    probe_wheels = tuple(own) if len(own) < len(sim_wheels) else None  # None: the whole track state
    return WheelGroup(index, core_wheels, offsets[list(own)], build_vehicle(scenario).static_wheel_loads_n()[list(own)],
                      start, end - start, scenario, influence, tuple(sim_wheels), probe_wheels,
                      _window_phase_m(-first_m, sc.track.sleeper_spacing_m))


def _window_phase_m(behind_m: float, spacing_m: float) -> float:
    """The window phase that makes a simulation whose leading wheel is behind_m behind the train's
    move its window when the train's leading wheel passes a sleeper: then its full and reduced bays
    are the coupled train's, in the same world places at the same times (the probes read the rail
    through them)."""
    phase = behind_m % spacing_m
    return 0.0 if phase >= spacing_m * (1.0 - 1e-12) else phase
