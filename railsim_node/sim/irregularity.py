"""Vertical shapes along the rail: surface irregularities and the rail's initial deformation.

Heights are in metres, positive upwards, as functions of the world position x along the track.
Random roughness uses the German track-irregularity spectrum for vertical level (low and high
disturbance classes; Claus & Schiehlen 1998, widely used since in vehicle-track studies),
    S(W) = A W_c^2 / ((W^2 + W_r^2)(W^2 + W_c^2))   [m^2 / (rad/m)],
drawn as a sum of cosines with seeded random phases (the spectral representation method).
"""

from __future__ import annotations

import numpy as np

from .params import Defect

GERMAN_SPECTRA = {  # A [m rad], W_c [rad/m], W_r [rad/m]
    "german_low": (4.032e-7, 0.8246, 0.0206),
    "german_high": (1.080e-6, 0.8246, 0.0206),
}
RANDOM_COMPONENTS = 400


def german_psd(wavenumber_rad_m: np.ndarray, spectrum: str) -> np.ndarray:
    a, wc, wr = GERMAN_SPECTRA[spectrum]
    w2 = np.asarray(wavenumber_rad_m) ** 2
    return a * wc**2 / ((w2 + wr**2) * (w2 + wc**2))


class _RandomProfile:
    def __init__(self, defect: Defect):
        rng = np.random.default_rng(defect.seed)
        lo, hi = 2 * np.pi / defect.max_wavelength_m, 2 * np.pi / defect.min_wavelength_m
        edges = np.geomspace(lo, hi, RANDOM_COMPONENTS + 1)
        self.wavenumber = np.sqrt(edges[:-1] * edges[1:])
        self.amplitude = np.sqrt(2.0 * german_psd(self.wavenumber, defect.spectrum) * np.diff(edges))
        self.phase = rng.uniform(0.0, 2 * np.pi, RANDOM_COMPONENTS)

    def height(self, x: np.ndarray) -> np.ndarray:
        out = np.zeros_like(x)
        for start in range(0, x.size, 4096):  # bounded temporary memory
            xs = x[start:start + 4096]
            out[start:start + 4096] = np.cos(np.multiply.outer(xs, self.wavenumber) + self.phase) @ self.amplitude
        return out


def _window(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (x >= lo) & (x <= hi)


class RailShape:
    """Sum of defects; `height_m(x)` is vectorised over world positions."""

    def __init__(self, defects: tuple[Defect, ...]):
        self.defects = defects
        self._random = {i: _RandomProfile(d) for i, d in enumerate(defects) if d.type == "random"}

    @property
    def is_flat(self) -> bool:
        return not self.defects

    def height_m(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        z = np.zeros_like(x)
        for i, d in enumerate(self.defects):
            z += self._one(i, d, x)
        return z

    def _one(self, i: int, d: Defect, x: np.ndarray) -> np.ndarray:
        half = d.length_m / 2
        u = x - d.position_m
        if d.type in ("dip", "bump"):
            sign = -1.0 if d.type == "dip" else 1.0
            return np.where(np.abs(u) <= half, sign * 0.5 * d.depth_m * (1 + np.cos(np.pi * u / half)), 0.0)
        if d.type == "joint":
            return np.where(np.abs(u) <= half, -d.depth_m * (1 - np.abs(u) / half), 0.0)
        if d.type == "step":
            return d.depth_m * np.clip((u + half) / d.length_m, 0.0, 1.0)
        on = _window(x, d.position_m, d.position_m + d.length_m)
        if d.type == "corrugation":
            return np.where(on, d.depth_m * np.sin(2 * np.pi * u / d.wavelength_m), 0.0)
        out = np.zeros_like(x)  # random
        if on.any():
            out[on] = self._random[i].height(x[on])
        return out


class SurfaceTable:
    """A tabulated rail shape on a uniform grid, extended forward and trimmed behind as the
    wheels move, so that long runs keep flat memory."""

    def __init__(self, shape: RailShape, spacing_m: float = 2.5e-4, block_m: float = 2.0):
        self.shape = shape
        self.spacing_m = spacing_m
        self.block_n = int(round(block_m / spacing_m))
        self.origin_m = 0.0
        self.values_m = np.zeros(0)
        self.max_m = 0.0  # highest point of the table (bounds which contact sections can touch)

    def cover(self, x_lo: float, x_hi: float) -> None:
        """Ensure the table spans [x_lo, x_hi]; regenerate only what is new."""
        end = self.origin_m + self.values_m.size * self.spacing_m
        if self.values_m.size and x_lo >= self.origin_m and x_hi <= end - self.spacing_m:
            return
        new_origin = np.floor(x_lo / self.spacing_m) * self.spacing_m
        n = int(np.ceil((x_hi - new_origin) / self.spacing_m)) + self.block_n
        x = new_origin + self.spacing_m * np.arange(n)
        if self.shape.is_flat:
            values = np.zeros(n)
        else:
            values = np.empty(n)
            reuse_from = int(round((new_origin - self.origin_m) / self.spacing_m))
            old_n = self.values_m.size
            # Keep the part of the old table we still cover; compute the rest.
            keep_lo, keep_hi = max(reuse_from, 0), min(old_n, reuse_from + n)
            if self.values_m.size and keep_lo < keep_hi:
                dst = slice(keep_lo - reuse_from, keep_hi - reuse_from)
                values[dst] = self.values_m[keep_lo:keep_hi]
                fresh = np.ones(n, dtype=bool)
                fresh[dst] = False
                values[fresh] = self.shape.height_m(x[fresh])
            else:
                values[:] = self.shape.height_m(x)
        self.origin_m, self.values_m = float(new_origin), values
        self.max_m = float(values.max(initial=0.0))
