"""Streaming anti-alias filtering, decimation and seeded noise (block by block, flat memory).

    dec = StreamingDecimator(in_rate_hz=100e3, out_rate_hz=10e3, order=8, cutoff_ratio=0.4)
    t_out, y_out = dec.process(t_in, x_in)   # x_in (n, channels); call again with the next block

The low-pass is a Butterworth filter in second-order sections (scipy.signal.butter(..., output=
"sos")) run with `sosfilt`, its state carried from one block to the next, so the output does not
depend on how the input is cut into blocks. Its state starts at the steady state of the first
input sample (no start-up step: loads and forces start at their static values). Then every q-th
sample is kept (q = in_rate / out_rate, a whole number): the one whose input sample number is a
multiple of q, so output times are multiples of 1 / out_rate whatever the blocks.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from ..sim import ParameterError


def decimation_factor(in_rate_hz: float, out_rate_hz: float, where: str = "rate_hz") -> int:
    q = int(round(in_rate_hz / out_rate_hz))
    if q < 1 or abs(in_rate_hz / q - out_rate_hz) > 1e-6 * out_rate_hz:
        raise ParameterError(f"{where}: {out_rate_hz:g} Hz does not divide the probe rate {in_rate_hz:g} Hz "
                             f"(1 / (solver.dt_s * probe_every)); choose {in_rate_hz:g} / N Hz")
    return q


class StreamingDecimator:
    def __init__(self, in_rate_hz: float, out_rate_hz: float, order: int | None = 8, cutoff_ratio: float = 0.4,
                 where: str = "rate_hz"):
        self.in_rate_hz = float(in_rate_hz)
        self.out_rate_hz = float(out_rate_hz)
        self.q = decimation_factor(in_rate_hz, out_rate_hz, where)
        self.cutoff_hz = cutoff_ratio * out_rate_hz if order else None
        if order:
            if self.cutoff_hz >= 0.5 * in_rate_hz:
                raise ParameterError(f"{where}: filter cutoff {self.cutoff_hz:g} Hz is not below the probe Nyquist "
                                     f"frequency {0.5 * in_rate_hz:g} Hz")
            self.sos = signal.butter(order, self.cutoff_hz, btype="low", output="sos", fs=in_rate_hz)
        else:
            self.sos = None
        self._zi: np.ndarray | None = None

    def reset(self) -> None:
        self._zi = None

    def group_delay_s(self, f_hz: float = 0.0) -> float:
        """Filter delay at frequency f (at 0 Hz by default), s."""
        if self.sos is None:
            return 0.0
        b, a = signal.sos2tf(self.sos)
        w = 2 * np.pi * max(f_hz, 1e-3 * self.cutoff_hz) / self.in_rate_hz
        _, gd = signal.group_delay((b, a), w=[w])
        return float(gd[0]) / self.in_rate_hz

    def process(self, t_s: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """t_s (n,) input sample times on the probe grid, x (n, channels) -> (t_out, y_out)."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[0] != t_s.shape[0]:
            raise ValueError(f"x: expected shape ({t_s.shape[0]}, channels), got {x.shape}")
        if x.shape[0] == 0:
            return np.zeros(0), np.zeros((0, x.shape[1]))
        if self.sos is not None:
            if self._zi is None:
                self._zi = signal.sosfilt_zi(self.sos)[:, :, None] * x[0][None, None, :]
            y, self._zi = signal.sosfilt(self.sos, x, axis=0, zi=self._zi)
        else:
            y = x
        n = np.rint(t_s * self.in_rate_hz).astype(np.int64)
        keep = np.flatnonzero(n % self.q == 0)
        return t_s[keep], y[keep]


class NoiseSource:
    """White Gaussian noise of standard deviation `std`, from its own seeded stream: the same
    seed gives the same noise whatever the blocks (numpy's Generator draws in sequence)."""

    def __init__(self, std: float, seed: int, stream: int = 0):
        self.std = float(std)
        self._seed = (int(seed), int(stream))
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(np.random.SeedSequence(self._seed[0], spawn_key=(self._seed[1],)))

    def __call__(self, shape) -> np.ndarray:
        if self.std == 0.0:
            return np.zeros(shape)
        return self.std * self._rng.standard_normal(shape)
