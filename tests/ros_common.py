"""What the ROS and recording tests share: DDS isolation and a test-side node.

DDS isolation: every test that touches ROS gets its own ROS_DOMAIN_ID (from a per-run random
base) and runs confined to the loopback interface (DDS_CONFINED); the test-side node uses a
private rclpy Context, so the parallel test runs of other engineers never cross-talk."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
NODE_EXE = Path(sys.executable).with_name("railsim-node")
# The shipped Fast DDS profile binds every DDS socket to 127.0.0.1 (docs/ros.md, "Confining the
# node to one host"). SUBNET, not LOCALHOST: Jazzy's rmw_fastrtps adds its own UDP transport on
# all interfaces for LOCALHOST; with the profile, discovery is local anyway.
DDS_PROFILE = REPO / "msgs_config" / "fastdds_localhost.xml"
DDS_CONFINED = {"FASTRTPS_DEFAULT_PROFILES_FILE": str(DDS_PROFILE),  # Fast DDS 2.x (Jazzy)
                "FASTDDS_DEFAULT_PROFILES_FILE": str(DDS_PROFILE),  # Fast DDS 3.x
                "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
# The tests draw ids 1-89 in turn; 90-101 are the benchmarks' (each its own: bench_node 91,
# bench_recording 92, bench_rerun 93, soak_node 94-100) and tests/viz/test_node_rerun.py's (101), so
# a benchmark's node running beside the suite never answers a test's probe (a soak on an id the
# suite drew once fed its /diagnostics to test_no_burst_after_a_stall).
TEST_DOMAINS = 89
_domains = iter(range(random.Random(os.getpid() ^ time.time_ns()).randrange(0, TEST_DOMAINS), 10**6))


def next_domain() -> int:
    return next(_domains) % TEST_DOMAINS + 1


@pytest.fixture
def ros_env(monkeypatch):
    """(domain id, environment for subprocesses) of one test."""
    domain = next_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    for name, value in DDS_CONFINED.items():
        monkeypatch.setenv(name, value)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return domain, env


class Probe:
    """A test-side node: subscriptions that store what arrives, service calls."""

    def __init__(self, domain_id: int, name: str = "railsim_probe"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node(f"{name}_{os.getpid()}", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}

    def subscribe(self, topic: str, msg_type, qos) -> list:
        got = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, lambda m: got.append(m), qos)
        return got

    def subscribe_raw(self, topics: dict, qos: dict | None = None) -> dict[str, list]:
        """topic -> list of (raw CDR bytes, receive time), for {topic: "pkg/msg/Type"}."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from railsim_node.recording.schemas import message_class
        got: dict[str, list] = {}
        for topic, ty in topics.items():
            lst = got.setdefault(topic, [])
            q = (qos or {}).get(topic) or QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
            self.node.create_subscription(message_class(ty), topic,
                                          lambda b, lst=lst: lst.append((bytes(b), time.perf_counter())), q, raw=True)
        return got

    def spin_until(self, cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return cond()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def answers(self, client, srv_type, end: float) -> bool:
        """Call a service without an effect until it answers (an answer is lost while the server
        has not matched the client's reply reader yet) or time.monotonic() passes `end`."""
        while time.monotonic() < end:
            future = client.call_async(srv_type.Request())
            if self.spin_until(future.done, 2.0):
                return True
        return False

    def handshake(self, node: str = "/railsim_node", timeout: float = 60.0) -> bool:
        """True once `node` answered a client made now, after this probe's subscriptions (on its
        effect-free ~/list_parameters): DDS announces a participant's readers in order on one
        reliable channel, so `node` has then matched those subscriptions too, and nothing it
        publishes from now on goes unheard. Instead of a fixed wait for the readers to match."""
        from rcl_interfaces.srv import ListParameters
        client = self.node.create_client(ListParameters, f"{node}/list_parameters")
        try:
            return client.wait_for_service(timeout_sec=timeout) and self.answers(client, ListParameters,
                                                                                   time.monotonic() + timeout)
        finally:
            self.node.destroy_client(client)

    def wait_for_publishers(self, topics, timeout: float = 20.0) -> bool:
        return self.spin_until(lambda: all(self.node.count_publishers(t) > 0 for t in topics), timeout)

    def call(self, srv_type, name: str, request=None, timeout: float = 20.0):
        client = self.node.create_client(srv_type, name)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f"service {name} not available"
            future = client.call_async(request if request is not None else srv_type.Request())
            assert self.spin_until(future.done, timeout), f"service {name} did not answer"
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)


READER = Path(__file__).with_name("reliable_reader.py")


def reliable_reader(env: dict, topic: str, node: str, count: int = 0, timeout_s: float = 60.0) -> subprocess.Popen:
    """tests/reliable_reader.py in a subprocess, its stdout a text pipe (what it prints: see there)."""
    return subprocess.Popen([sys.executable, str(READER), topic, node, str(count), str(timeout_s)], env=env,
                            stdout=subprocess.PIPE, text=True)


def _ros_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return "''" if v == "" else v
    return repr(v)


class NodeProcess:
    """railsim-node in a subprocess; stdout+stderr collected in a file."""

    def __init__(self, env: dict, tmp: Path, params: dict, extra_args=(), cwd: Path = REPO):
        self.log_path = tmp / f"node-{time.monotonic_ns()}.log"
        args = [str(NODE_EXE), *extra_args, "--ros-args"]
        # The 3D view is on by default (rerun=save); tests that do not ask for it leave it off.
        # Passed unquoted, as users type it (`-p rerun:=off` arrives as the YAML boolean false).
        params = {"rerun": "off", **params}
        for k, v in params.items():
            args += ["-p", f"{k}:={_ros_value(v)}"]
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(args, env=env, cwd=cwd, stdout=self._log, stderr=subprocess.STDOUT)

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text()

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f"railsim-node still running after {timeout} s; log:\n{self.log()}")

    def signal(self, sig) -> None:
        self.proc.send_signal(sig)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()


@pytest.fixture
def node_processes(ros_env, tmp_path):
    """start(params, extra_args=(), cwd=REPO) -> NodeProcess; every node is stopped afterwards."""
    started = []

    def start(params: dict, extra_args=(), cwd: Path = REPO) -> NodeProcess:
        node = NodeProcess(ros_env[1], tmp_path, params, extra_args, cwd)
        started.append(node)
        return node

    yield start
    for n in started:
        n.stop()
