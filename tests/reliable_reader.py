"""A reliable WrenchStamped reader in a process of its own, for the tests that stop one with SIGSTOP
(it then acknowledges nothing) to see what a publisher does about it.

    python reliable_reader.py TOPIC NODE COUNT TIMEOUT_S

prints "ready" once NODE has matched the reader (ros_common.Probe.handshake; "no answer" if it
had not within TIMEOUT_S), then takes messages until it has COUNT (0: until it is killed) and
prints how many. The domain is the environment's ROS_DOMAIN_ID, as the test's node has it.

A stopped process announces nothing, and once its lease (Fast DDS: 20 s) is over the publisher
forgets it and stops waiting for it: a test on a loaded machine would then see a publisher that
was never kept waiting. So the reader's lease never ends (the case of a subscriber alive but too
slow to acknowledge): the test's DDS profile with an infinite lease added."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ros_common import DDS_PROFILE, Probe  # noqa: E402  (after the path it is found on)

INFINITE_LEASE = "<discovery_config><leaseDuration><sec>DURATION_INFINITY</sec></leaseDuration></discovery_config>"


def _probe_that_never_expires() -> Probe:
    """A Probe whose participant has an infinite lease; the profile file is only read while the
    participant is made, so it is gone again before the reader is used."""
    profile = DDS_PROFILE.read_text().replace("<builtin>", "<builtin>" + INFINITE_LEASE, 1)
    fd, path = tempfile.mkstemp(suffix=".xml")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(profile)
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = path
        return Probe(int(os.environ["ROS_DOMAIN_ID"]), "reliable_reader")
    finally:
        os.unlink(path)


def main(topic: str, node: str, count: int, timeout_s: float) -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    probe = _probe_that_never_expires()
    got = probe.subscribe(topic, WrenchStamped, QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE))
    print("ready" if probe.handshake(node, timeout_s) else "no answer", flush=True)
    while count == 0 or len(got) < count:
        probe.executor.spin_once(timeout_sec=0.1)
    print(len(got), flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]))
