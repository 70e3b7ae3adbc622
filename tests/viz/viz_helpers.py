"""Helpers of the 3D view tests (imported by name: pytest puts this folder on sys.path)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

RERUN = str(Path(sys.executable).parent / "rerun")


def verify(path: Path) -> None:
    """`rerun rrd verify` must pass."""
    out = subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]


def rrd_column(path: Path, entity: str, component: str) -> tuple[np.ndarray, list]:
    """(sim times in s, values) of one component of one entity, read back with RrdReader."""
    from rerun.chunk import RrdReader

    times, values = [], []
    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        if component in rb.schema.names:
            times.append(rb.column("sim_time").cast("int64").to_numpy())
            values += rb.column(component).to_pylist()
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    return t[order] * 1e-9, [values[i] for i in order]


def rrd_column_static(path: Path, entity: str, component: str) -> list:
    """The value of one component of one entity's static (logged once) data."""
    from rerun.chunk import RrdReader

    for chunk in RrdReader(str(path)).store().stream().to_chunks():
        if chunk.entity_path == entity and chunk.is_static:
            rb = chunk.to_record_batch()
            if component in rb.schema.names:
                return rb.column(component).to_pylist()[0]
    raise KeyError((entity, component))


def independent_messages(mcap: Path, topic: str):
    """(stamps, messages) decoded by mcap-ros2-support, not by our code."""
    from mcap_ros2.reader import read_ros2_messages

    msgs = [m.ros_msg for m in read_ros2_messages(str(mcap), topics=[topic])]
    return np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs]), msgs


def picture(path: Path) -> np.ndarray:
    import matplotlib.image

    return np.asarray(matplotlib.image.imread(str(path)))[..., :3]


def snapshot(argv: list[str], capsys) -> None:
    """Run `railsim snapshot`; skip on a machine without any Vulkan adapter."""
    from railsim_node.cli import main

    code = main(["snapshot", *argv])
    err = capsys.readouterr().err
    if code != 0 and "graphics adapter" in err:  # pragma: no cover
        pytest.skip("no Vulkan adapter (install mesa-vulkan-drivers)")
    assert code == 0, err


def listening_hosts(port: int) -> set[str]:
    """The local addresses of the TCP sockets listening on `port` (from /proc/net/tcp{,6})."""
    import ipaddress

    hosts = set()
    for name, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:  # pragma: no cover - no IPv6
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if state != "0A" or int(p, 16) != port:  # 0A = LISTEN
                continue
            raw = bytes.fromhex(addr)
            # /proc prints each 32-bit word little-endian.
            raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
            hosts.add(str(ipaddress.ip_address(raw)))
    return hosts


def mimalloc_purge_delays(text: str) -> list[str]:
    """The purge delay each mimalloc of a process reports at start-up with MIMALLOC_VERBOSE=1
    (lines like "mimalloc: option 'purge_delay': 0")."""
    return [ln.split(":")[-1].strip() for ln in text.splitlines() if "option 'purge_delay'" in ln]
