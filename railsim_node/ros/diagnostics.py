"""The node's /diagnostics message from plain numbers (no node, no clock: tests build it directly).

One DiagnosticStatus `railsim_node: simulation`: level ERROR after a solver failure, WARN while
behind the real-time target, else OK; the values are strings in a fixed order (docs/ros.md).
"""

from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .messages import clock_message, stamp_ns

STATUS_NAME = "railsim_node: simulation"


@dataclass(frozen=True)
class ChunkStats:
    """The last chunk the node ran."""
    steps: int = 0
    wall_s: float = 0.0  # stepping and publishing
    core_s: float = 0.0  # stepping alone
    newton_iterations_max: int = 0
    in_contact: bool = True  # every wheel in contact at the chunk's last sample


@dataclass(frozen=True)
class NodeStatus:
    state: str  # running | paused | done | failed
    sim_time_s: float
    dt_s: float
    real_time_factor_target: float
    real_time_factor_achieved: float  # over the last few seconds
    real_time_factor_run: float  # since start, resume or reset
    lag_s: float  # sim time the target is ahead of the node
    pending_rebuild: bool
    chunk: ChunkStats = ChunkStats()
    failure: str | None = None  # the solver's message after a failure
    extra: tuple[tuple[str, str], ...] = ()  # more (key, value) pairs, after the fixed ones (a passage's)


def status_values(s: NodeStatus) -> dict[str, str]:
    c = s.chunk
    return {
        "state": s.state,
        "sim_time_s": f"{s.sim_time_s:.9f}",
        "real_time_factor_target": f"{s.real_time_factor_target:g}",
        "real_time_factor_achieved": f"{s.real_time_factor_achieved:.6g}",
        "real_time_factor_run": f"{s.real_time_factor_run:.6g}",
        "chunk_steps": str(c.steps),
        "chunk_sim_s": f"{c.steps * s.dt_s:.6g}",
        "chunk_wall_s": f"{c.wall_s:.6g}",
        "step_cost_us": f"{1e6 * c.wall_s / c.steps:.4g}" if c.steps else "0",
        "core_step_cost_us": f"{1e6 * c.core_s / c.steps:.4g}" if c.steps else "0",
        "lag_s": f"{s.lag_s:.6g}",
        "newton_iterations_max": str(c.newton_iterations_max),
        "contact": "in_contact" if c.in_contact else "lost",
        "pending_rebuild": str(s.pending_rebuild).lower(),
        **dict(s.extra),
    }


def diagnostic_status(s: NodeStatus) -> DiagnosticStatus:
    st = DiagnosticStatus(name=STATUS_NAME, hardware_id="railsim")
    if s.state == "failed":
        st.level, st.message = DiagnosticStatus.ERROR, f"failed: {s.failure}"  # a solver, a worker, a feed: the reason says which
    elif s.lag_s > 0:
        st.level, st.message = DiagnosticStatus.WARN, "behind the real-time target; running at the best rate"
    else:
        st.level, st.message = DiagnosticStatus.OK, s.state
    st.values = [KeyValue(key=k, value=v) for k, v in status_values(s).items()]
    return st


def diagnostic_array(s: NodeStatus) -> DiagnosticArray:
    """The whole message, stamped with the sim time."""
    msg = DiagnosticArray(status=[diagnostic_status(s)])
    msg.header.stamp = clock_message(stamp_ns(s.sim_time_s)).clock
    return msg
