"""The train a scenario describes, wheel by wheel, after its draws: what a ground-truth table of a
passage lists (index, wagon, axle, static load, payload, flats with their depth)."""

from __future__ import annotations

from dataclasses import dataclass

from .params import Scenario
from .simulation import wheel_params
from .train_wheels import wagon_payloads_kg
from .vehicle import build_vehicle
from .wheel import flat_depth_m


@dataclass(frozen=True)
class FlatRecord:
    length_m: float
    depth_m: float  # the depth the model uses: chord depth for a sharp flat
    shape: str
    angle_deg: float


@dataclass(frozen=True)
class WheelRecord:
    index: int  # from the front, 0 first
    wagon: int
    axle: int  # in its wagon (bogie layout: in the bogie), 0 first
    offset_m: float  # x relative to the leading wheel (<= 0)
    static_load_n: float  # on rigid supports: weights, payload share and extra_load_n
    payload_kg: float  # its wagon's
    extra_load_n: float
    first_flat_contact_time_s: float  # the first flat's leading edge at the rail (flat wheels)
    flats: tuple[FlatRecord, ...]


def resolved_wheels(sc: Scenario, offsets_m=None, static_loads_n=None) -> list[WheelRecord]:
    """Every wheel of the scenario's train with its flats and load, explicit or drawn. Given
    offsets_m and static_loads_n (a train passage's plan has them, wagon by wagon), the whole
    train's vehicle is not built (its cost grows with the cube of the train's length)."""
    if offsets_m is None or static_loads_n is None:
        vehicle = build_vehicle(sc)
        offsets_m, static_loads_n = vehicle.wheel_offset_m, vehicle.static_wheel_loads_n()
    payloads = wagon_payloads_kg(sc.train)
    extra = {w.index: w.extra_load_n for w in sc.train.wheels}
    per_wagon = 4 if sc.train.layout in ("wagon", "train") else sc.train.n_wheels
    records = []
    for i, wp in enumerate(wheel_params(sc)):
        wagon = i // per_wagon
        flats = tuple(FlatRecord(f.length_m, float(flat_depth_m(wp.radius_m, f)), f.shape, f.angle_deg)
                      for f in wp.flats)
        records.append(WheelRecord(index=i, wagon=wagon, axle=i % per_wagon, offset_m=float(offsets_m[i]),
                                   static_load_n=float(static_loads_n[i]), payload_kg=float(payloads[wagon]),
                                   extra_load_n=extra.get(i, 0.0),
                                   first_flat_contact_time_s=wp.first_flat_contact_time_s, flats=flats))
    return records
