"""How a train's passage over a wayside site is cut into independently simulated wheel groups.

A group is `wagons_per_group` whole wagons: couplers carry no vertical force, so wagons are
independent vehicles, while the car body couples the two bogies of a wagon (a bogie cut out of
its wagon would carry a different load and dynamics). What a group neglects is the track between
it and its neighbours: the end axles of two coupled wagons are wagon_length - bogie_spacing -
axle_spacing apart (3.42 m at the defaults), where the static deflection of a beam on an elastic
foundation is -2.5 % of the deflection under a wheel (`docs/validation.md`, "Decomposed passage
versus the coupled train").

Each group runs in its own moving window from its leading wheel `influence_m` before the site's
first probe until its last wheel is `influence_m` past the last probe. `influence_m` follows from
the decay of the static response (a group whose flat would be at the rail then starts a little
earlier), whose envelope is sqrt(2) exp(-beta x) (deflection, pad force;
shear force exp(-beta x)), beta = (k / (4 E I L_p))^(1/4) with k the sleeper's support stiffness:
outside it, a group's contribution to the site's signals is below `tolerance` of its value under
the wheel. Its time offset in the passage is whole steps (a multiple of probe_every), so its probe
samples fall on the passage's sample grid.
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


def site_extent_m(probes: tuple[Probe, ...], sleeper_spacing_m: float) -> tuple[float, float]:
    """World x of the first and the last probe."""
    if not probes:
        raise ParameterError("instruments: the list is empty; give at least one instrument")
    x = [p.x_m if p.kind in RAIL_KINDS else p.sleeper * sleeper_spacing_m for p in probes]
    return min(x), max(x)


@dataclass(frozen=True)
class WheelGroup:
    """One independently simulated group: its wheels (train numbering), where its simulation
    starts in the passage (`start_step`, its own step 0) and how long it runs."""

    index: int
    wheels: tuple[int, ...]
    wheel_offset_m: np.ndarray  # offsets in the train (<= 0), like Simulation.wheel_offset_m
    static_wheel_load_n: np.ndarray
    start_step: int
    n_steps: int
    scenario: Scenario  # the group alone: start position, its wheels' flats, phases and loads

    @property
    def end_step(self) -> int:
        return self.start_step + self.n_steps


@dataclass(frozen=True)
class PassagePlan:
    scenario: Scenario  # the whole train
    groups: tuple[WheelGroup, ...]
    influence_m: float
    site_m: tuple[float, float]
    n_wheels: int

    @property
    def end_step(self) -> int:
        """The passage's last step: the last group has left the site's influence."""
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
                    start_m: float, start_s: float) -> Scenario:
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
        output=dataclasses.replace(sc.output, field_rate_hz=0.0))


def _window_reach_m(sc: Scenario) -> float:
    """How far the moving window reaches ahead of the leading wheel and behind the last one."""
    return (sc.track.window_sleepers // 2) * sc.track.sleeper_spacing_m


def plan_passage(sc: Scenario, probes: tuple[Probe, ...], probe_every: int = 1, wagons_per_group: int = 1,
                 influence_m: float | None = None) -> PassagePlan:
    """Cut the train of `sc` (layout `train` or `wagon`) into groups of whole wagons, in train order."""
    if sc.train.layout not in ("train", "wagon"):
        raise ParameterError(f"train.layout: {sc.train.layout!r}; a passage needs 'train' or 'wagon'")
    n_wagons = sc.train.wagons if sc.train.layout == "train" else 1
    if not isinstance(wagons_per_group, int) or not 1 <= wagons_per_group <= n_wagons:
        raise ParameterError(f"wagons_per_group: {wagons_per_group!r} is outside the allowed range [1, {n_wagons}]")
    influence = influence_length_m(sc) if influence_m is None else float(influence_m)
    site = site_extent_m(probes, sc.track.sleeper_spacing_m)
    reach = _window_reach_m(sc)
    if not 0.0 < influence <= reach - (site[1] - site[0]):
        raise ParameterError(
            f"passage influence_m: {influence:.3g} m is outside the allowed range (0, {reach - site[1] + site[0]:.3g}] "
            f"(the window's reach ahead of a wheel, track.window_sleepers // 2 bays, less the site's length)")
    wheels = wheel_params(sc)
    dt, speed, x0 = sc.solver.dt_s, sc.vehicle.speed_m_s, sc.vehicle.start_position_m
    wagon_wheels = 4
    groups = []
    for g, first_wagon in enumerate(range(0, n_wagons, wagons_per_group)):
        k = min(wagons_per_group, n_wagons - first_wagon)
        indices = range(first_wagon * wagon_wheels, (first_wagon + k) * wagon_wheels)
        lead_m = -first_wagon * sc.train.wagon_length_m
        probe = dataclasses.replace(sc, train=dataclasses.replace(sc.train, layout="train", wagons=k, wheels=(),
                                                                  payloads=(), loads=None))
        vehicle = build_vehicle(probe)  # offsets and statics of a group of k wagons
        offsets = lead_m + vehicle.wheel_offset_m
        start = max(0, math.floor((site[0] - influence - x0 - lead_m) / speed / dt))
        start -= start % probe_every
        back = probe_every * math.ceil(FLAT_CLEARANCE_RAD * sc.wheel.radius_m / speed / dt / probe_every)
        while start > 0 and _flat_at_contact(wheels, indices, start * dt, speed):
            start = max(0, start - back)  # earlier: a longer lead-in, never a shorter one
        end = max(start, math.ceil((site[1] + influence - x0 - offsets.min()) / speed / dt))
        start_s = start * dt
        scenario = _group_scenario(sc, k, wheels, indices, x0 + lead_m + speed * start_s, start_s)
        groups.append(WheelGroup(g, tuple(indices), offsets, build_vehicle(scenario).static_wheel_loads_n(),
                                 start, end - start, scenario))
    return PassagePlan(sc, tuple(groups), influence, site, len(wheels))
