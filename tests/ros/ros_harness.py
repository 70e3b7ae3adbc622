"""Real DDS between processes: railsim-node in a subprocess, a probe node in the test process.

Each test gets its own ROS_DOMAIN_ID (from a per-run random base) and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; the probe uses a private rclpy Context."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NODE_EXE = Path(sys.executable).with_name("railsim-node")
# short scenario: 0.02 s of sim time at dt 1e-5, outputs at 2 kHz (samples) and 500 Hz (fields)
FAST = {"dt_s": 1e-5, "duration_s": 0.02, "output_rate_hz": 2000.0, "field_rate_hz": 500.0,
        "record_path": "", "real_time_factor": 0.0}

_domains = iter(range(random.Random(os.getpid() ^ time.time_ns()).randrange(0, 50), 10**6))


def _ros_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return "''" if v == "" else v
    return repr(v)


class NodeProcess:
    """railsim-node in a subprocess; stdout+stderr collected in a file."""

    def __init__(self, env: dict, tmp: Path, params: dict, extra_args=()):
        self.log_path = tmp / f"node-{time.monotonic_ns()}.log"
        args = [str(NODE_EXE), *extra_args, "--ros-args"]
        for k, v in params.items():
            args += ["-p", f"{k}:={_ros_value(v)}"]
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(args, env=env, cwd=REPO, stdout=self._log, stderr=subprocess.STDOUT)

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


class Probe:
    """A test-side node: subscriptions that store (message, receive time), service calls."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node(f"railsim_probe_{os.getpid()}", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}

    def subscribe(self, topic: str, msg_type, qos) -> list:
        got = self.received.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic, lambda m: got.append(m), qos)
        return got

    def subscribe_map(self, builder_types: dict, qos: dict) -> None:
        from railsim_node.ros.node import message_class
        for topic, ty in builder_types.items():
            self.subscribe(topic, message_class(ty), qos[topic])

    def spin_until(self, cond, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return cond()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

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

    def trigger(self, name: str):
        from std_srvs.srv import Trigger
        return self.call(Trigger, f"/railsim_node/{name}")

    def set_parameters(self, **values):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self.call(SetParameters, "/railsim_node/set_parameters", req).results

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)


@pytest.fixture
def ros_env(monkeypatch):
    domain = next(_domains) % 100 + 1
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return domain, env


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env[0])
    yield p
    p.close()


@pytest.fixture
def start_node(ros_env, tmp_path):
    started = []

    def start(extra_args=(), **params) -> NodeProcess:
        full = dict(FAST, **params)
        node = NodeProcess(ros_env[1], tmp_path, full, extra_args)
        started.append(node)
        return node

    yield start
    for n in started:
        n.stop()


def builder_for(**params):
    """The MessageBuilder of the scenario the node runs with these parameters (topic names, QoS)."""
    from railsim_node.ros.messages import MessageBuilder
    from railsim_node.ros.params import build_scenario
    from railsim_node.ros.topics import load_topic_map
    from railsim_node.sim import Simulation
    full = dict(FAST, **params)
    phys = {k: full[k] for k in ("dt_s", "duration_s", "output_rate_hz", "field_rate_hz") if k in full}
    sim = Simulation(build_scenario("", "", phys))
    return MessageBuilder(sim, load_topic_map())
