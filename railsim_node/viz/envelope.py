"""A long signal reduced to its min/max envelope: per time bin the lowest and the highest sample,
each at the time it occurred. Drawn as one line through those points in time order, the envelope
touches every peak of the signal (a wheel's impact is never thinned away, as dropping samples
would), at a cost set by the number of bins instead of the samples. Filled block by block, in any
order, so a passage of millions of samples never has to be in memory at once."""

from __future__ import annotations

import math

import numpy as np


class Envelope:
    def __init__(self, start_s: float, bin_s: float, n_bins: int):
        if not (bin_s > 0 and math.isfinite(bin_s)):
            raise ValueError(f"bin_s: {bin_s} must be a positive number")
        if n_bins < 1:
            raise ValueError(f"n_bins: {n_bins} must be at least 1")
        self.start_s, self.bin_s, self.n_bins = float(start_s), float(bin_s), int(n_bins)
        self.lo = np.full(n_bins, np.inf)
        self.hi = np.full(n_bins, -np.inf)
        self.lo_time_s = np.full(n_bins, np.nan)
        self.hi_time_s = np.full(n_bins, np.nan)
        self.samples = 0

    @classmethod
    def spanning(cls, start_s: float, end_s: float, *, bin_s: float | None = None,
                 n_bins: int | None = None) -> "Envelope":
        """Bins of bin_s over [start_s, end_s], or n_bins of them (one of the two)."""
        span = max(end_s - start_s, 0.0)
        if (bin_s is None) == (n_bins is None):
            raise ValueError("give bin_s or n_bins")
        if bin_s is None:
            bin_s = span / n_bins if span > 0 else 1.0
        else:
            n_bins = int(math.floor(span / bin_s)) + 1
        return cls(start_s, bin_s, n_bins)

    def add(self, time_s: np.ndarray, values: np.ndarray) -> None:
        """Take a block of samples (any order; non-finite values are skipped)."""
        t, v = np.asarray(time_s, float), np.asarray(values, float)
        ok = np.isfinite(v)
        t, v = t[ok], v[ok]
        if t.size == 0:
            return
        self.samples += int(t.size)
        bins = np.clip(np.floor((t - self.start_s) / self.bin_s).astype(np.int64), 0, self.n_bins - 1)
        order = np.lexsort((v, bins))  # by bin, then by value
        b = bins[order]
        first = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
        last = np.r_[first[1:], b.size] - 1
        where = b[first]
        i_lo, i_hi = order[first], order[last]
        lower = v[i_lo] < self.lo[where]
        self.lo[where[lower]], self.lo_time_s[where[lower]] = v[i_lo][lower], t[i_lo][lower]
        higher = v[i_hi] > self.hi[where]
        self.hi[where[higher]], self.hi_time_s[where[higher]] = v[i_hi][higher], t[i_hi][higher]

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, values): every bin's min and max (one point where they are the same sample),
        in time order."""
        filled = np.isfinite(self.lo)
        t = np.concatenate([self.lo_time_s[filled], self.hi_time_s[filled]])
        v = np.concatenate([self.lo[filled], self.hi[filled]])
        order = np.lexsort((v, t))
        t, v = t[order], v[order]
        keep = np.r_[True, (t[1:] != t[:-1]) | (v[1:] != v[:-1])]
        return t[keep], v[keep]
