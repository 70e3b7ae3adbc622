"""railsim simulate --instruments --mcap: the instrument topics in the recording, read back with
an independent decoder (mcap-ros2-support)."""

import json

import numpy as np
import pytest
import yaml
from instrument_helpers import MID_CRIB_4_M, SPEED_M_S
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from railsim_node.cli import main
from railsim_node.instruments.config import DEFAULT_INSTRUMENTS_FILE

T_HIT = 0.01
DURATION_S = 0.037  # the wheel passes the last gauge of the site (crib 5) at 0.0355 s
PREFIX = "/railsim/instruments"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    d = tmp_path_factory.mktemp("inst_rec")
    mcap, summary = d / "run.mcap", d / "run.json"
    code = main(["simulate", "--set", "solver.dt_s=1e-5", "--set", f"solver.duration_s={DURATION_S}",
                 "--set", f"vehicle.start_position_m={MID_CRIB_4_M - SPEED_M_S * T_HIT}",
                 "--set", f"wheel.first_flat_contact_time_s={T_HIT}",
                 "--instrument-set", "instruments.pad_4.noise_std=50.0",
                 "--mcap", str(mcap), "--summary", str(summary)])
    assert code == 0
    topics: dict[str, list] = {}
    with mcap.open("rb") as f:
        for _, channel, message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if channel.topic.startswith(PREFIX) or channel.topic.endswith("contact_force"):
                topics.setdefault(channel.topic, []).append((message.log_time, decoded))
    return topics, json.loads(summary.read_text())


def test_every_instrument_topic_at_its_rate(recorded):
    topics, _ = recorded
    cfg = yaml.safe_load(topics[f"{PREFIX}/config"][0][1].data)
    for item in cfg["instruments"]:
        assert item["channels"][0]["unit"] in ("N", "m/s^2")
        for topic in item["topics"]:
            msgs = topics[topic]
            assert len(msgs) == pytest.approx(DURATION_S * item["rate_hz"], abs=1)
            stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in msgs])
            assert np.array_equal(stamps, [t for t, _ in msgs])  # log time = sim-time stamp
            assert np.all(np.diff(stamps) == round(1e9 / item["rate_hz"]))


def test_loads_and_detector(recorded):
    topics, summary = recorded
    (wheel,) = summary["instruments"]["wheels"]
    load = np.array([m.wrench.force.z for _, m in topics[f"{PREFIX}/crib_4/load"]])
    strain = np.array([[m.vector.x, m.vector.y, m.vector.z] for _, m in topics[f"{PREFIX}/crib_4/strain"]])
    cal = summary["instruments"]["calibration_n_per_strain"]
    assert load.max() == pytest.approx(wheel["peak_load_n"], rel=1e-9)
    assert np.allclose(cal * strain[:, 2], load, rtol=1e-9, atol=1e-6)
    assert np.allclose(strain[:, 0] - strain[:, 1], strain[:, 2])
    (stamp, diag), = topics[f"{PREFIX}/detector"]
    (status,) = diag.status
    values = {kv.key: kv.value for kv in status.values}
    assert float(values["peak_load_n"]) == pytest.approx(wheel["peak_load_n"], rel=1e-6)
    assert wheel["alarm_index"] >= 1 and status.name.endswith("wheel 0")
    assert status.level in (b"\x01", b"\x02", 1, 2)  # WARN / ERROR (byte as the decoder gives it)


def test_noise_only_where_asked(recorded):
    topics, _ = recorded
    pad4 = np.array([m.wrench.force.z for _, m in topics[f"{PREFIX}/pad_4/force"]])
    pad5 = np.array([m.wrench.force.z for _, m in topics[f"{PREFIX}/pad_5/force"]])
    # 50 N white noise on pad 4 shows in the second differences (std sqrt(6) x 50 N); pad 5 is smooth.
    assert 40.0 < np.std(np.diff(pad4[50:250], 2)) / np.sqrt(6) < 60.0
    assert np.std(np.diff(pad5[50:250], 2)) < 5.0


def test_bad_instrument_values_are_one_line(capsys):
    assert main(["simulate", "--set", "solver.dt_s=3e-5", "--set", "solver.duration_s=0.001",
                 "--instruments", str(DEFAULT_INSTRUMENTS_FILE)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "instruments.crib_1.rate_hz: 50000 Hz does not divide the probe rate" in err


def test_bulk_encoding_is_rclpy_serialization():
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu

    from railsim_node.recording.cdr import TemplateEncoder, wire_bytes
    from railsim_node.ros.instrument_messages import _imu_template

    enc = TemplateEncoder("sensor_msgs/msg/Imu", _imu_template("world"), ("linear_acceleration.z",))
    stamps = np.array([20_000, 1_000_000_040_000, 3 * 10**9 + 7])
    values = np.array([[1.5], [-2.25e3], [0.0]])
    for data, s, v in zip(enc.encode(stamps, values), stamps.tolist(), values[:, 0].tolist()):
        m = _imu_template("world")
        m.header.stamp = Time(sec=s // 10**9, nanosec=s % 10**9)
        m.linear_acceleration.z = v
        assert isinstance(m, Imu) and data == wire_bytes("sensor_msgs/msg/Imu", serialize_message(m))
