"""The node's /diagnostics content (ros/diagnostics.py) from given numbers, without a node."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus

from railsim_node.ros.diagnostics import ChunkStats, NodeStatus, diagnostic_array, status_values

KEYS = ["state", "sim_time_s", "real_time_factor_target", "real_time_factor_achieved", "real_time_factor_run",
        "chunk_steps", "chunk_sim_s", "chunk_wall_s", "step_cost_us", "core_step_cost_us", "lag_s",
        "newton_iterations_max", "contact", "pending_rebuild"]


def _status(**changes) -> NodeStatus:
    values = dict(state="running", sim_time_s=1.25, dt_s=1e-5, real_time_factor_target=0.5,
                  real_time_factor_achieved=0.4987654321, real_time_factor_run=0.5012345678, lag_s=0.0,
                  pending_rebuild=False,
                  chunk=ChunkStats(steps=5000, wall_s=0.0456, core_s=0.0321, newton_iterations_max=3, in_contact=True))
    values.update(changes)
    return NodeStatus(**values)


def test_values_in_order_and_formatted():
    assert status_values(_status()) == {
        "state": "running", "sim_time_s": "1.250000000", "real_time_factor_target": "0.5",
        "real_time_factor_achieved": "0.498765", "real_time_factor_run": "0.501235",
        "chunk_steps": "5000", "chunk_sim_s": "0.05", "chunk_wall_s": "0.0456",
        "step_cost_us": "9.12", "core_step_cost_us": "6.42", "lag_s": "0",
        "newton_iterations_max": "3", "contact": "in_contact", "pending_rebuild": "false"}
    assert list(status_values(_status())) == KEYS


def test_before_any_chunk_costs_are_zero():
    v = status_values(_status(state="paused", chunk=ChunkStats()))
    assert (v["chunk_steps"], v["step_cost_us"], v["core_step_cost_us"], v["contact"]) == ("0", "0", "0", "in_contact")


def test_levels_ok_behind_failed():
    msg = diagnostic_array(_status())
    assert len(msg.status) == 1
    st = msg.status[0]
    assert (st.name, st.hardware_id, st.level, st.message) == ("railsim_node: simulation", "railsim",
                                                               DiagnosticStatus.OK, "running")
    assert [kv.key for kv in st.values] == KEYS
    behind = diagnostic_array(_status(lag_s=0.25)).status[0]
    assert behind.level == DiagnosticStatus.WARN and "behind" in behind.message
    assert {kv.key: kv.value for kv in behind.values}["lag_s"] == "0.25"
    failed = diagnostic_array(_status(state="failed", lag_s=0.25, failure="Newton did not converge at t = 0.1 s",
                                      chunk=ChunkStats(steps=10, in_contact=False))).status[0]
    assert failed.level == DiagnosticStatus.ERROR  # a failure outranks being behind
    assert failed.message == "failed: Newton did not converge at t = 0.1 s"
    assert {kv.key: kv.value for kv in failed.values}["contact"] == "lost"
    assert {kv.key: kv.value for kv in diagnostic_array(_status(pending_rebuild=True)).status[0].values}[
        "pending_rebuild"] == "true"


def test_stamped_with_the_sim_time():
    stamp = diagnostic_array(_status(sim_time_s=12.000345)).header.stamp
    assert (stamp.sec, stamp.nanosec) == (12, 345_000)
