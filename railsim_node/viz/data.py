"""What the 3D view and the report draw, as plain numpy arrays in the core's conventions (SI,
vertical values down-positive), built from the simulation's `SampleBlock`s or from an MCAP
recording (`recording_data.py`). No rerun and no matplotlib here."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass
class Frames:
    """Whole-track snapshots (the layout of `TrackFields` plus the vehicle), shapes (f, ...)."""

    time_s: np.ndarray  # (f,)
    window_origin_m: np.ndarray  # (f,)
    rail_deflection_m: np.ndarray  # (f, nodes), down +
    sleeper_displacement_m: np.ndarray  # (f, sleepers)
    soil_displacement_m: np.ndarray  # (f, sleepers, 3)
    wheel_position_m: np.ndarray  # (f, wheels)
    wheel_angle_rad: np.ndarray  # (f, wheels)
    contact_normal_force_n: np.ndarray  # (f, wheels)
    vehicle_displacement_m: np.ndarray  # (f, wheels, 4): car body, bogie, wheelset, contact mass

    def __len__(self) -> int:
        return int(self.time_s.size)

    def take(self, index) -> "Frames":
        return Frames(**{f.name: getattr(self, f.name)[index] for f in fields(self)})


@dataclass
class Series:
    """Time series at the output rate, shapes (k, ...); down-positive like the core."""

    time_s: np.ndarray
    contact_normal_force_n: np.ndarray  # (k, wheels)
    penetration_m: np.ndarray  # (k, wheels)
    rail_deflection_m: np.ndarray  # (k, wheels), rail under the wheel centre
    rail_velocity_m_s: np.ndarray  # (k, wheels)
    rail_acceleration_m_s2: np.ndarray  # (k, wheels)
    sleeper_acceleration_m_s2: np.ndarray  # (k, observed)
    soil_acceleration_m_s2: np.ndarray  # (k, observed, 3)

    def __len__(self) -> int:
        return int(self.time_s.size)

    def take(self, index) -> "Series":
        return Series(**{f.name: getattr(self, f.name)[index] for f in fields(self)})


def interp_rows(t: np.ndarray, t_src: np.ndarray, values: np.ndarray) -> np.ndarray:
    """values (k, ...) sampled at t_src, linearly interpolated at t (clamped at the ends)."""
    flat = values.reshape(values.shape[0], -1)
    out = np.empty((t.size, flat.shape[1]))
    for c in range(flat.shape[1]):
        out[:, c] = np.interp(t, t_src, flat[:, c])
    return out.reshape((t.size,) + values.shape[1:])


def frames_from_block(block, vehicle_t: np.ndarray, vehicle_u: np.ndarray) -> Frames:
    """The block's track snapshots, with the vehicle displacement (samples vehicle_t, vehicle_u)
    interpolated at their times."""
    f = block.fields
    if vehicle_t.size:
        u = interp_rows(f.time_s, vehicle_t, vehicle_u)
    else:
        u = np.zeros((len(f), f.wheel_position_m.shape[1], 4))
    return Frames(time_s=f.time_s, window_origin_m=f.window_origin_m, rail_deflection_m=f.rail_deflection_m,
                  sleeper_displacement_m=f.sleeper_displacement_m, soil_displacement_m=f.soil_displacement_m,
                  wheel_position_m=f.wheel_position_m, wheel_angle_rad=f.wheel_angle_rad,
                  contact_normal_force_n=f.contact_normal_force_n, vehicle_displacement_m=u)


def series_from_block(block) -> Series:
    return Series(time_s=block.time_s, contact_normal_force_n=block.contact_normal_force_n,
                  penetration_m=block.penetration_m, rail_deflection_m=block.rail_deflection_m,
                  rail_velocity_m_s=block.rail_velocity_m_s, rail_acceleration_m_s2=block.rail_acceleration_m_s2,
                  sleeper_acceleration_m_s2=block.sleeper_acceleration_m_s2,
                  soil_acceleration_m_s2=block.soil_acceleration_m_s2)
