"""Our files are what rosbag2 writes, and independent readers open them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader

from railsim_node.recording import Recording
from railsim_node.recording.cdr import wire_bytes
from railsim_node.recording.schemas import SEPARATOR, message_definition

from recording_helpers import BIN, REPO, SHORT, synthetic_file


def _builder():
    from railsim_node.ros.messages import MessageBuilder
    from railsim_node.ros.topics import load_topic_map
    from railsim_node.sim import Simulation, load_scenario
    sim = Simulation(load_scenario(None, SHORT))
    return sim, MessageBuilder(sim, load_topic_map())


def test_schema_closure_has_every_dependency_once():
    text = message_definition("visualization_msgs/msg/MarkerArray")
    names = [line[5:] for line in text.splitlines() if line.startswith("MSG: ")]
    assert len(names) == len(set(names))
    for dep in ("visualization_msgs/Marker", "std_msgs/Header", "builtin_interfaces/Time",
                "builtin_interfaces/Duration", "geometry_msgs/Point", "std_msgs/ColorRGBA"):
        assert dep in names
    assert f"\n{SEPARATOR}\nMSG: std_msgs/Header\n" in text


def test_rosbag2_layout(offline_file):
    with open(offline_file, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2"
    assert summary.statistics.message_count > 0 and summary.statistics.chunk_count >= 1
    assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg"
        assert schema.name.count("/") == 2 and "/msg/" in schema.name
        if schema.name != "rosgraph_msgs/msg/Clock" and schema.name != "std_msgs/msg/String":
            assert b"MSG: builtin_interfaces/Time" in schema.data
        qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert isinstance(qos, list) and qos[0]["reliability"] in ("reliable", "best_effort")
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
    bag = yaml.safe_load(meta["rosbag2"]["serialized_metadata"])
    assert bag["version"] == 9 and bag["storage_identifier"] == "mcap"
    assert bag["message_count"] == summary.statistics.message_count
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in bag["topics_with_message_count"]}
    by_channel = summary.statistics.channel_message_counts
    assert {t: n for t, n in counts.items() if n} == {summary.channels[c].topic: n for c, n in by_channel.items()}
    assert set(counts) == {c.topic for c in summary.channels.values()}
    assert "scenario_yaml" in meta["railsim"] and meta["railsim"]["railsim_version"]


def test_log_time_is_the_stamp(offline_file):
    from mcap_ros2.decoder import DecoderFactory
    with open(offline_file, "rb") as f:
        for _s, ch, msg, ros in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            stamp = getattr(getattr(ros, "header", None), "stamp", None) or getattr(ros, "clock", None)
            if stamp is not None and ch.topic != "/railsim/scenario":
                assert msg.log_time == msg.publish_time == stamp.sec * 10**9 + stamp.nanosec, ch.topic


def test_rosbags_anyreader_decodes_everything(offline_file):
    from rosbags.highlevel import AnyReader
    with AnyReader([offline_file]) as reader:  # types from the file's own schemas
        n = 0
        for conn, _t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            n += 1
        assert n == reader.message_count > 0
        assert all(c.ext.offered_qos_profiles for c in reader.connections)


def test_mcap_ros2_decodes_everything(offline_file):
    from mcap_ros2.decoder import DecoderFactory
    with open(offline_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        n = sum(1 for _ in reader.iter_decoded_messages())
    assert n == Recording(offline_file).message_count


def test_rerun_mcap_check(offline_file):
    p = subprocess.run([str(BIN / "rerun"), "mcap", "check", str(offline_file)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    rows = [line for line in p.stdout.splitlines() if line.strip().startswith(("ok", "warn", "error", "fail"))]
    assert rows and all(r.strip().startswith("ok") for r in rows), p.stdout


def test_file_holds_what_the_builder_makes(offline_file):
    """Content and order: the offline file equals MessageBuilder's messages, serialized."""
    from rclpy.serialization import serialize_message
    from railsim_node.ros.messages import clock_message
    sim, builder = _builder()
    types = builder.topic_types()
    expected = []
    total = int(round(sim.scenario.solver.duration_s / sim.dt_s))
    while sim.steps < total:
        block = sim.step(min(20000, total - sim.steps))
        expected += [(t, s, wire_bytes(types[t], serialize_message(m))) for t, m, s in builder.messages(block)]
        t_ns = int(round(sim.time_s * 1e9))
        expected.append(("/clock", t_ns, wire_bytes("rosgraph_msgs/msg/Clock", serialize_message(clock_message(t_ns)))))
    got = [(m.topic, m.log_time, m.data) for m in Recording(offline_file).messages()]
    assert got == expected


def test_wire_bytes_match_an_independent_serializer():
    """Cut-to-content, zero-padded CDR == rosbags' serializer (which ROS 2 subscribers interoperate with)."""
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    sim, builder = _builder()
    types = builder.topic_types()
    msgs = builder.messages(sim.step(5000))
    assert {types[t] for t, _, _ in msgs} >= {"sensor_msgs/msg/JointState", "sensor_msgs/msg/PointCloud2",
                                              "visualization_msgs/msg/MarkerArray", "sensor_msgs/msg/Imu"}
    for topic, msg, _ in msgs:
        ty = types[topic]
        data = wire_bytes(ty, serialize_message(msg))
        independent = bytes(store.serialize_cdr(store.deserialize_cdr(data, ty), ty))
        # the same content; between processes it arrives zero-padded to a multiple of 4 bytes
        assert data[:len(independent)] == independent, topic
        assert len(data) == (len(independent) + 3) // 4 * 4 and not any(data[len(independent):]), topic
        assert wire_bytes(ty, data) == data  # idempotent


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_compression_choices(tmp_path, compression):
    path = synthetic_file(tmp_path / f"{compression}.mcap", compression=compression)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert {c.compression for c in chunks} == {"" if compression == "none" else compression}
    assert Recording(path).message_count == 110


def test_wire_bytes_are_what_another_process_receives(ros, ros_env):
    """Messages another process publishes as objects (its rmw serializes them) arrive at a raw
    subscription as exactly wire_bytes(serialize_message(msg)): the bytes our files hold. One
    message of every topic (publish_once.py builds the same ones as _builder())."""
    from rclpy.serialization import serialize_message
    from railsim_node.ros.messages import clock_message
    sim, builder = _builder()
    types, qos = builder.topic_types(), builder.qos()
    firsts = {}
    for topic, msg, _ in builder.messages(sim.step(5000)):
        firsts.setdefault(topic, msg)
    firsts["/clock"] = clock_message(123_456_789)
    got = ros.subscribe_raw({t: types[t] for t in firsts}, {t: qos[t] for t in firsts})
    proc = subprocess.Popen([sys.executable, str(Path(__file__).with_name("publish_once.py")), *SHORT],
                            env=ros_env[1], cwd=REPO, stderr=subprocess.PIPE, text=True)
    try:
        assert ros.spin_until(lambda: all(got[t] for t in firsts), 60), [t for t in firsts if not got[t]]
    finally:
        proc.kill()
        proc.wait()
    for topic, msg in firsts.items():
        assert got[topic][0][0] == wire_bytes(types[topic], serialize_message(msg)), topic


def test_bulk_serialized_equals_one_by_one():
    """MessageBuilder.serialized (per-sample topics from cdr.TemplateEncoder) == its messages
    serialized and cut one by one: same topics, stamps, order and bytes."""
    from rclpy.serialization import serialize_message
    sim, builder = _builder()
    _, twin = _builder()
    types = builder.topic_types()
    for n in (10, 4990):  # one sample (10 kHz, dt 1e-5); then fields and the markers at 0.05 s
        block = sim.step(n)
        one_by_one = [(t, wire_bytes(types[t], serialize_message(m)), s) for t, m, s in builder.messages(block)]
        assert "/railsim/markers" in {t for t, _, _ in one_by_one} or n == 10
        assert twin.serialized(block) == one_by_one  # the twin converts the same blocks
