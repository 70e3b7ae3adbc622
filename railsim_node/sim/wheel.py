"""The wheel's radius R(phi) as a truncated Fourier series, with sharp and rounded flats.

The exact profile (round wheel with flats cut into it) is sampled around the circumference, its
Fourier series is truncated to `harmonics` terms, and the truncated series is sampled on a fine
table that the contact kernel interpolates. So the contact sees exactly the series, not the cut
geometry, and the number of harmonics is a real model parameter whose convergence we can show.

Angles: body angle phi, measured in the wheel; the material point at phi is at the bottom (in
contact) when the wheel's rotation angle theta equals phi.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import Flat, WheelParams

TABLE_SIZE = 1 << 16  # 96 urad per sample: 47 um of tread on a 0.495 m wheel
_EXACT_SAMPLES = 1 << 16


def chord_flat_depth_m(radius_m: float, length_m: float) -> float:
    """Depth of a sharp (chord) flat: R - sqrt(R^2 - L^2/4), about L^2 / (8 R)."""
    return radius_m - np.sqrt(radius_m**2 - length_m**2 / 4.0)


def flat_depth_m(radius_m: float, flat: Flat) -> float:
    if flat.shape == "rounded" and flat.depth_m > 0:
        return flat.depth_m
    return chord_flat_depth_m(radius_m, flat.length_m)


def exact_radius_m(phi: np.ndarray, params: WheelParams) -> np.ndarray:
    """R(phi) of the cut geometry, before Fourier truncation."""
    r0 = params.radius_m
    radius = np.full_like(phi, r0, dtype=float)
    for flat in params.flats:
        rel = np.angle(np.exp(1j * (phi - np.deg2rad(flat.angle_deg))))  # wrapped to (-pi, pi]
        if flat.shape == "sharp":
            half_angle = np.arcsin(flat.length_m / (2.0 * r0))
            on = np.abs(rel) < half_angle
            # A chord at distance R cos(half_angle) from the centre: R(phi) = R cos(a) / cos(phi).
            cut = r0 * np.cos(half_angle) / np.cos(rel[on])
        else:
            half_angle = flat.length_m / (2.0 * r0)  # the recess spans length_m of tread
            on = np.abs(rel) < half_angle
            depth = flat_depth_m(r0, flat)
            cut = r0 - 0.5 * depth * (1.0 + np.cos(np.pi * rel[on] / half_angle))
        radius[on] = np.minimum(radius[on], cut)
    return radius


@dataclass(frozen=True)
class WheelProfile:
    """R(phi) from its truncated Fourier series, tabulated for the contact kernel."""

    radius_m: float
    harmonics: int
    coefficients: np.ndarray  # complex rfft coefficients a_k (k = 0..harmonics) of R(phi)
    table_m: np.ndarray  # R(phi) - radius_m at phi = 2 pi i / TABLE_SIZE, plus one wrap sample

    @classmethod
    def from_params(cls, params: WheelParams) -> "WheelProfile":
        phi = 2.0 * np.pi * np.arange(_EXACT_SAMPLES) / _EXACT_SAMPLES
        spectrum = np.fft.rfft(exact_radius_m(phi, params)) / _EXACT_SAMPLES
        kept = spectrum[: params.harmonics + 1].copy()
        # Sample the truncated series on the table grid (zero-padded inverse transform).
        padded = np.zeros(TABLE_SIZE // 2 + 1, dtype=complex)
        padded[: kept.size] = kept
        table = np.fft.irfft(padded * TABLE_SIZE, n=TABLE_SIZE) - params.radius_m
        table = np.append(table, table[0])
        return cls(params.radius_m, params.harmonics, kept, table)

    def radius_at(self, phi: np.ndarray) -> np.ndarray:
        """Evaluate the truncated series directly (reference for the table)."""
        phi = np.asarray(phi, dtype=float)
        k = np.arange(self.coefficients.size)
        terms = np.exp(1j * np.multiply.outer(phi, k)) * self.coefficients
        weights = np.where(k == 0, 1.0, 2.0)
        return np.real(terms @ weights) if phi.ndim else float(np.real(terms @ weights))

    def table_radius_at(self, phi: np.ndarray) -> np.ndarray:
        """Linear interpolation in the table, as the contact kernel does it."""
        pos = np.mod(phi, 2.0 * np.pi) * (TABLE_SIZE / (2.0 * np.pi))
        # np.mod of a tiny negative angle rounds to exactly 2 pi: clamp to the last interval, as
        # the kernel does.
        i = np.minimum(np.floor(pos).astype(int), TABLE_SIZE - 1)
        frac = pos - i
        return self.radius_m + (1.0 - frac) * self.table_m[i] + frac * self.table_m[i + 1]


def initial_rotation_rad(params: WheelParams, speed_m_s: float) -> float:
    """Wheel angle at t = 0 so the first flat's leading edge reaches the bottom at the set time."""
    if not params.flats:
        return 0.0
    flat = params.flats[0]
    r0 = params.radius_m
    half = (np.arcsin(flat.length_m / (2 * r0)) if flat.shape == "sharp"
            else flat.length_m / (2 * r0))
    leading_edge = np.deg2rad(flat.angle_deg) - half
    return float(leading_edge - speed_m_s / r0 * params.first_flat_contact_time_s)
