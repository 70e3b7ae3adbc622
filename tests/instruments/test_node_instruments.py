"""railsim-node with instruments_file: the instrument topics over real DDS (node in a subprocess)."""

import yaml
from ros_common import REPO, Probe, node_processes, ros_env  # noqa: F401  (pytest fixtures)

PREFIX = "/railsim/instruments"
PARAMS = {"dt_s": 1e-5, "duration_s": 0.02, "output_rate_hz": 2000.0, "field_rate_hz": 0.0, "record_path": "",
          "real_time_factor": 0.0, "start_paused": True,
          "instruments_file": str(REPO / "msgs_config" / "instruments.yaml")}


def test_node_publishes_and_records_the_instruments(ros_env, node_processes, tmp_path):
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    probe = Probe(ros_env[0])
    try:
        data_qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        loads = probe.subscribe(f"{PREFIX}/crib_4/load", WrenchStamped, data_qos)
        imus = probe.subscribe(f"{PREFIX}/sleeper_4_acc/imu", Imu, data_qos)
        config = probe.subscribe(f"{PREFIX}/config", String, latched)
        record = tmp_path / "node.mcap"
        node = node_processes(dict(PARAMS, record_path=str(record)))
        assert probe.wait_for_publishers([f"{PREFIX}/crib_4/load", f"{PREFIX}/config"], 60.0), node.log()
        assert probe.call(Trigger, "/railsim_node/resume", timeout=30.0).success
        assert probe.spin_until(lambda: len(loads) >= 1000 and len(imus) >= 1000 and config, 60.0), \
            (len(loads), len(imus), node.log())
        assert node.wait(30.0) == 0
    finally:
        probe.close()
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in loads]
    assert len(loads) == 1000 and stamps == [20_000 * (i + 1) for i in range(1000)]  # 50 kHz, sim time
    items = {i["name"]: i for i in yaml.safe_load(config[0].data)["instruments"]}
    assert items["crib_4"]["channels"][0] == {"name": "load", "unit": "N"}
    assert items["sleeper_4_acc"]["channels"][0]["unit"] == "m/s^2"
    # the node's recording holds what it published
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    with record.open("rb") as f:
        recorded = [deserialize_message(m.data, WrenchStamped)
                    for _, _, m in make_reader(f).iter_messages(topics=[f"{PREFIX}/crib_4/load"])]
    assert [(r.header.stamp, r.wrench.force.z) for r in recorded] == [(m.header.stamp, m.wrench.force.z) for m in loads]
