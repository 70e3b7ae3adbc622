"""Anti-alias filter + decimator and seeded noise: block independence, attenuation, the grid."""

import numpy as np
import pytest

from railsim_node.instruments.filters import NoiseSource, StreamingDecimator
from railsim_node.sim import ParameterError

IN_HZ, OUT_HZ = 100e3, 25e3


def _tone(f_hz, n=4000):
    t = np.arange(1, n + 1) / IN_HZ
    return t, np.column_stack([np.sin(2 * np.pi * f_hz * t), np.full(n, 3.0)])


def test_blocks_do_not_matter():
    t, x = _tone(3000.0)
    whole = StreamingDecimator(IN_HZ, OUT_HZ).process(t, x)
    dec = StreamingDecimator(IN_HZ, OUT_HZ)
    cuts = [0, 7, 333, 334, 2001, 4000]
    parts = [dec.process(t[a:b], x[a:b]) for a, b in zip(cuts, cuts[1:])]
    assert np.array_equal(np.concatenate([p[0] for p in parts]), whole[0])
    assert np.allclose(np.concatenate([p[1] for p in parts]), whole[1], rtol=0, atol=1e-12)
    assert np.allclose(np.round(whole[0] * OUT_HZ), whole[0] * OUT_HZ)  # on the output grid


def test_passes_the_band_and_stops_aliases():
    dec = StreamingDecimator(IN_HZ, OUT_HZ, order=8, cutoff_ratio=0.4)
    _, low = dec.process(*_tone(2000.0))
    dec = StreamingDecimator(IN_HZ, OUT_HZ, order=8, cutoff_ratio=0.4)
    _, high = dec.process(*_tone(30000.0))  # above the output Nyquist (12.5 kHz): would alias
    assert np.abs(low[200:, 0]).max() == pytest.approx(1.0, abs=0.02)
    assert np.abs(high[200:, 0]).max() < 1e-3
    assert low[-1, 1] == pytest.approx(3.0)  # DC gain 1, no start-up step from a constant


def test_rate_must_divide_the_probe_rate():
    with pytest.raises(ParameterError, match="rate_hz: 30000 Hz does not divide the probe rate 100000 Hz"):
        StreamingDecimator(IN_HZ, 30e3)


def test_noise_is_seeded_and_sized():
    a, b, c = NoiseSource(2.0, 5), NoiseSource(2.0, 5), NoiseSource(2.0, 5, stream=1)
    x = np.concatenate([a(1000), a(9000)])
    assert np.array_equal(x, b(10000))
    assert not np.array_equal(x[:100], c(100))
    assert np.std(x) == pytest.approx(2.0, rel=0.05)
    assert not NoiseSource(0.0, 1)(5).any()
