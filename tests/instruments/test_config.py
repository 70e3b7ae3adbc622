"""msgs_config/instruments.yaml: loading, overrides and one-line errors naming the key."""

import pytest

from railsim_node.instruments import load_instruments
from railsim_node.sim import ParameterError


def test_default_file():
    cfg = load_instruments(None)
    kinds = {i.kind for i in cfg.instruments}
    assert kinds == {"shear_bridge", "rail_accelerometer", "sleeper_accelerometer", "load_cell"}
    assert all(i.rate_hz == 50000.0 and i.filter.cutoff_ratio < 0.5 for i in cfg.instruments)
    assert cfg.detector.alarm_levels_n == (350e3, 400e3)
    bridge = next(i for i in cfg.instruments if i.kind == "shear_bridge")
    assert bridge.units == ("N", "1", "1") and bridge.channels[0] == "load"


def test_overrides_by_name_and_index():
    cfg = load_instruments(None, ["instruments.crib_4.noise_std=1e-6", "instruments.0.seed=7",
                                  "detector.alarm_levels_n=[400000, 300000]", "defaults.rate_hz=25000"])
    by = {i.name: i for i in cfg.instruments}
    assert by["crib_4"].noise_std == 1e-6 and cfg.instruments[0].seed == 7
    assert cfg.detector.alarm_levels_n == (300e3, 400e3)  # sorted
    assert {i.rate_hz for i in cfg.instruments} == {25000.0}


@pytest.mark.parametrize("override, message", [
    ("defaults.rate_hz=60000", r"instruments.crib_1.rate_hz: 60000 is outside the allowed range \(0.0, 50000.0\]"),
    ("instruments.pad_4.kind=thermometer", "instruments.pad_4.kind: 'thermometer' is not one of"),
    ("defaults.filter={order: 8, cutoff_ratio: 0.7}", "cutoff_ratio: 0.7 is outside the allowed range"),
    ("instruments.crib_9.noise_std=1", "instruments.crib_9: no instrument named"),
    ("topics.qos.reliability=sometimes", "topics.qos.reliability: 'sometimes' is not one of"),
    ("detector.alarm_levels_n=[-5]", r"detector.alarm_levels_n\[0\]: -5 is outside"),
    ("instruments.crib_1.noise_std=-1", "instruments.crib_1.noise_std: -1 is outside"),
    ("bogus=1", "bogus: unknown key"),
])
def test_errors_name_the_key(override, message):
    with pytest.raises(ParameterError, match=message):
        load_instruments(None, [override])


def test_position_is_required(tmp_path):
    f = tmp_path / "i.yaml"
    f.write_text("instruments:\n  - {name: a, kind: load_cell}\n")
    with pytest.raises(ParameterError, match="instruments.a.sleeper: a load_cell needs its position"):
        load_instruments(f)
