"""The instruments on the track: what a wheel impact load detector sees of one wheel, two wheels
and a whole wagon."""

import numpy as np
import pytest
from instrument_helpers import MID_CRIB_4_M, SPEED_M_S, run_instrumented

ROUND = "wheel.flats=[]"


@pytest.fixture(scope="module")
def single():
    # One round wheel from x = 1.5 m past the whole site (cribs 1-5 end at x = 3.26 m).
    return run_instrumented(ROUND, "vehicle.start_position_m=1.5", duration_s=0.07)


def test_round_wheel_reads_its_static_load(single):
    sim, iset, signals = single
    (w,) = iset.summary()["wheels"]
    static = sim.static_wheel_load_n[0]
    assert w["complete"] and w["bridges_measured"] == 4  # cribs 2 (partly behind the start) .. 5
    assert w["peak_load_n"] == pytest.approx(static, rel=0.03)
    assert w["mean_load_n"] == pytest.approx(static, rel=0.01)
    assert w["alarm_index"] == 0
    t, load = signals["crib_4"]
    # Outside the crib the bridge reads (almost) nothing: the load is the shear difference.
    x = 1.5 + SPEED_M_S * t
    assert np.abs(load[x > 3.0, 0]).max() < 0.05 * static


def test_signals_have_the_instrument_rates_and_units(single):
    _, iset, signals = single
    for spec in iset.config.instruments:
        t, v = signals[spec.name]
        assert v.shape == (t.size, len(spec.channels))
        assert np.allclose(np.diff(t), 1.0 / spec.rate_hz)
    t, acc = signals["sleeper_4_acc"]
    assert 0.1 < np.abs(acc).max() < 100.0  # m/s^2 of a sleeper under a round wheel at 100 km/h
    _, pad = signals["pad_4"]
    assert 0.2 * 1e5 < pad.max() < 0.5 * 1e5  # a pad carries a share of the 100 kN wheel


def test_flat_impact_at_the_passing_time():
    # The flat's first contact at t = 10 ms, in the middle of crib 4.
    t_hit = 0.01
    sim, iset, signals = run_instrumented(
        f"vehicle.start_position_m={MID_CRIB_4_M - SPEED_M_S * t_hit}", f"wheel.first_flat_contact_time_s={t_hit}",
        duration_s=0.02)
    (w,) = iset.summary()["wheels"]
    core = sim.summary()
    assert w["peak_bridge"] == "crib_4"
    assert t_hit < w["peak_time_s"] < t_hit + 4e-3
    # The detector's peak is the core's contact force peak, seen through the 20 kHz filter.
    assert w["peak_time_s"] == pytest.approx(core["peak_contact_force_time_s"], abs=3e-4)
    assert w["dynamic_ratio"] > 2.5 and w["alarm_index"] >= 1
    t, load = signals["crib_4"]
    assert load[t < t_hit - 2e-3, 0].max() == pytest.approx(sim.static_wheel_load_n[0], rel=0.03)


def _pad_peaks(signals, sim, sleeper_x_m):
    """Peak pad force while each wheel is within half a bay of the sleeper."""
    t, pad = signals["pad_4"]
    x0 = sim.scenario.vehicle.start_position_m + sim.wheel_offset_m
    out = []
    for x in x0:
        near = np.abs(x + SPEED_M_S * t - sleeper_x_m) < 0.27
        out.append(pad[near, 0].max())
    return np.array(out)


@pytest.mark.parametrize("spacing_m, interact", [(4.0, False), (1.0, True)])
def test_two_wheels(single, spacing_m, interact):
    """4 m apart each wheel loads the track as if alone; 1 m apart the rail shares each wheel's
    bowl with the other: pads and deflections see both, the crib bridges still see one wheel."""
    sim1, _, sig1 = single
    sim, iset, signals = run_instrumented(
        ROUND, "vehicle.start_position_m=1.5", "train.layout=bogie", f"train.axle_spacing_m={spacing_m}",
        duration_s=(1.9 + spacing_m) / SPEED_M_S)
    sleeper_x = 4 * sim.system.bay_m
    alone = _pad_peaks(sig1, sim1, sleeper_x)[0]
    pads = _pad_peaks(signals, sim, sleeper_x)
    deflection_ratio = sim.static_rail_deflection_m / sim1.static_rail_deflection_m[0]
    if interact:
        assert (pads > 1.2 * alone).all() and (deflection_ratio > 1.2).all()
    else:
        assert pads == pytest.approx([alone, alone], rel=0.02)
        assert deflection_ratio == pytest.approx([1.0, 1.0], abs=0.02)
    wheels = iset.summary()["wheels"]
    assert all(w["complete"] for w in wheels)
    assert [w["peak_load_n"] for w in wheels] == pytest.approx(list(sim.static_wheel_load_n), rel=0.04)


def test_whole_wagon_passes_with_its_own_loads():
    """A four-axle wagon (200 km/h, round wheels, wheel 1 carrying 40 kN more) passes a one-crib
    site: every wheel is measured once, at its own static load."""
    speed = 200 / 3.6
    sim, iset, _ = run_instrumented(
        ROUND, "train.layout=wagon", "vehicle.speed_kmh=200", "vehicle.start_position_m=2.0",
        "train.wheels=[{index: 1, extra_load_n: 40000}]", duration_s=(0.75 + 10.5) / speed,
        instrument_set=["instruments=[{name: crib_4, kind: shear_bridge, crib: 4}]"])
    wheels = iset.summary()["wheels"]
    assert [w["complete"] and w["bridges_measured"] for w in wheels] == [1, 1, 1, 1]
    static = sim.static_wheel_load_n
    assert static[1] == pytest.approx(static[0] + 40e3)
    assert [w["mean_load_n"] for w in wheels] == pytest.approx(list(static), rel=0.02)
    assert [w["peak_load_n"] for w in wheels] == pytest.approx(list(static), rel=0.03)
    # passing times follow the wheel offsets (0, -1.85, -8.65, -10.5 m)
    t_mid = [(MID_CRIB_4_M - 2.0 - off) / speed for off in sim.wheel_offset_m]
    assert all(abs(w["peak_time_s"] - t) < 0.45 * 0.4435 / speed for w, t in zip(wheels, t_mid))


def test_detector_gating_and_events_without_a_core():
    """The detector alone on a made-up signal: gating by wheel position, events once, JSON-safe."""
    import json
    from types import SimpleNamespace

    from railsim_node.instruments.config import DetectorSpec
    from railsim_node.instruments.detector import WheelDetector
    from railsim_node.instruments.instrument_set import Reading

    sim = SimpleNamespace(scenario=SimpleNamespace(vehicle=SimpleNamespace(start_position_m=0.0, speed_m_s=10.0)),
                          wheel_offset_m=np.array([0.0, -5.0]), static_wheel_load_n=np.array([1e5, 1e5]))
    det = WheelDetector(sim, [("c", 1.0, 1.5, 0.0)], DetectorSpec(alarm_levels_n=(3.5e5, 4e5), edge_margin_m=0.1))
    t = np.arange(1, 2001) * 1e-4  # 0.2 s: wheel 0 from 0 to 2 m, wheel 1 still at -3 m
    load = np.where((t > 0.11) & (t < 0.14), 1e5, 0.0)
    load[1250] = 3.8e5  # t = 0.1251 s, wheel 0 at 1.251 m: inside the gated zone [1.1, 1.4]
    det.feed({"c": Reading("c", t, load[:, None], ("load",), ("N",))})
    (event,) = det.events()
    assert event.wheel == 0 and event.peak_load_n == 3.8e5 and event.peak_time_s == pytest.approx(0.1251)
    assert event.alarm_index == 1 and event.alarm_level_n == 3.5e5 and event.dynamic_ratio == pytest.approx(3.8)
    assert det.events() == []  # once
    w1 = det.wheel_summaries()[1].as_dict()
    assert w1["bridges_measured"] == 0 and w1["peak_load_n"] is None and not w1["complete"]
    json.loads(json.dumps(w1), parse_constant=lambda c: pytest.fail(f"non-standard JSON {c}"))
