"""Helpers of the recording / replay tests (conftest.py holds the fixtures).

Short runs: solver.dt_s=1e-5, duration <= 0.05 s."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

from ros_common import REPO

BIN = Path(sys.executable).parent
RAILSIM = str(BIN / "railsim")
SHORT = ["solver.dt_s=1e-5", "solver.duration_s=0.05"]  # one marker snapshot (20 Hz) at 0.05 s
SPIN_S = 1e-4  # SteppedClock: one turn of the player's busy wait, and the least a timed wait takes
FLOAT_S = 1e-9  # rounding of SteppedClock's sums


class SteppedClock:
    """A player clock (recording.player.WallClock's interface) the test drives: a timed wait passes
    its whole timeout at once (at least SPIN_S, as a real one takes some time), one turn of the busy
    wait SPIN_S, so what a test checks of the schedule holds however loaded the machine is. An
    untimed wait (the player paused, no /clock) is a real wait for a notification when `pausable`,
    else a test error: nothing is to pause the player."""

    def __init__(self, pausable: bool = False):
        self.t = 0.0
        self.pausable = pausable
        self.idle_waits = 0  # untimed waits begun: the player paused, with nothing more to do
        self._idle = threading.Condition()
        self._gate: tuple[threading.Event, threading.Event] | None = None

    def now(self) -> float:
        return self.t

    def wait(self, cond, timeout) -> None:
        if timeout is None:
            assert self.pausable, "an untimed wait: nothing in this test pauses the player"
            with self._idle:
                self.idle_waits += 1
                self._idle.notify_all()
            cond.wait()
            if self._gate is not None:  # hold_next_wake: let others in before the player goes on
                held, self._gate = self._gate, None
                cond.release()
                held[0].set()
                held[1].wait()
                cond.acquire()
            return
        self.t += max(timeout, SPIN_S)

    def hold_next_wake(self) -> tuple[threading.Event, threading.Event]:
        """The next untimed wait, once woken, lets go of the player's lock and holds the player
        until the second event is set (the first is set when it holds): what a caller does then
        comes before the player acts on the call that woke it."""
        self._gate = (threading.Event(), threading.Event())
        return self._gate

    def until_idle(self, count: int, timeout: float = 20.0) -> bool:
        """Wait until the player has begun its count-th untimed wait (paused, all done before it).
        The player holds its lock from the count until it waits, so a call made after this returns
        is seen by that wait."""
        with self._idle:
            return self._idle.wait_for(lambda: self.idle_waits >= count, timeout)

    def spin(self) -> None:
        self.t += SPIN_S


def run_railsim(*args, env=None, timeout=120, check=True) -> subprocess.CompletedProcess:
    p = subprocess.run([RAILSIM, *map(str, args)], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
    if check and p.returncode != 0:
        raise AssertionError(f"railsim {' '.join(map(str, args))} -> {p.returncode}\n{p.stdout}\n{p.stderr}")
    return p


def simulate_to(path: Path, *extra) -> Path:
    """`railsim simulate --mcap path` of the short run."""
    sets = [a for s in SHORT for a in ("--set", s)]
    run_railsim("simulate", *sets, *extra, "--mcap", path)
    return path


def synthetic_file(path: Path, n: int = 100, spacing_ns: int = 10_000_000, **recorder_options) -> Path:
    """A recording of n WrenchStamped (force.z = i) and n/10 Clock messages, spaced spacing_ns."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from railsim_node.recording import Recorder
    types = {"/f": "geometry_msgs/msg/WrenchStamped", "/clock": "rosgraph_msgs/msg/Clock"}
    qos = {"/f": QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
           "/clock": QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)}
    with Recorder(path, types, qos, "name: synthetic\n", **recorder_options) as rec:
        for i in range(n):
            t = i * spacing_ns
            m = WrenchStamped()
            m.header.stamp.sec, m.header.stamp.nanosec = t // 10**9, t % 10**9
            m.header.frame_id = "world"
            m.wrench.force.z = float(i)
            rec.write("/f", m, t)
            if i % 10 == 0:
                c = Clock()
                c.clock.sec, c.clock.nanosec = t // 10**9, t % 10**9
                rec.write("/clock", c, t)
    return path


class ReplayControl:
    """Clients of `railsim replay`'s services (node railsim_replay), each made once and after the
    probe's subscriptions, the is_paused client last: once the replay has answered on it (the handshake of the module
    docstring), its services have matched every client's reply reader too, so no answer is lost
    (rmw_fastrtps drops the response to a client whose reply reader the server has not matched
    yet: "failed to send response (timeout)")."""

    def __init__(self, ros):
        from rcl_interfaces.srv import GetParameters, SetParameters
        from std_srvs.srv import Trigger
        self.ros = ros
        types = {**{n: Trigger for n in ("pause", "resume", "toggle_paused", "play_next", "stop")},
                 **{n: SetParameters for n in ("set_rate", "seek", "burst", "set_parameters")},
                 "get_rate": GetParameters, "get_parameters": GetParameters, "is_paused": Trigger}
        self.clients = {n: (t, ros.node.create_client(t, f"/railsim_replay/{n}")) for n, t in types.items()}

    def handshake(self, timeout: float = 60.0) -> bool:
        """True once the replay answered ~/is_paused (asked again while an answer is lost: it is
        the one call without an effect)."""
        end = time.monotonic() + timeout
        for _t, client in self.clients.values():
            if not client.wait_for_service(timeout_sec=max(end - time.monotonic(), 0.0)):
                return False
        srv_type, client = self.clients["is_paused"]
        return self.ros.answers(client, srv_type, end)

    def call(self, name, request=None):
        srv_type, client = self.clients[name]
        future = client.call_async(request if request is not None else srv_type.Request())
        assert self.ros.spin_until(future.done, 20), f"~/{name} did not answer"
        return future.result()

    def trigger(self, name):
        return self.call(name)

    def set(self, service, name, value):
        """Call a SetParameters-typed player service with its one argument; (successful, reason)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        result = self.call(service, SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])).results[0]
        return result.successful, result.reason

    def rate(self):
        from rcl_interfaces.srv import GetParameters
        rate = self.call("get_rate", GetParameters.Request(names=["rate"])).values[0].double_value
        param = self.call("get_parameters", GetParameters.Request(names=["rate"])).values[0].double_value
        assert rate == param  # ~/get_rate and the node parameter are one state
        return rate


def start_replay(ros, env: dict, path: Path, topics, *args) -> subprocess.Popen:
    """`railsim replay --start-paused --quiet path *args`, resumed once it has answered the probe
    `ros` (ReplayControl.handshake: then it has matched the probe's subscriptions, made before, and
    nothing it publishes goes unheard) and the probe sees its publishers on every topic."""
    control = ReplayControl(ros)
    proc = subprocess.Popen([RAILSIM, "replay", str(path), "--start-paused", "--quiet", *map(str, args)], cwd=REPO,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if not control.handshake():
        proc.kill()
        raise AssertionError(f"replay did not come up: {proc.communicate()[1]}")
    assert ros.spin_until(lambda: all(ros.node.count_publishers(t) for t in topics), 30), proc.poll()
    assert control.trigger("resume").success
    return proc
