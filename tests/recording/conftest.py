"""Fixtures of the recording / replay tests (helpers in recording_helpers.py; DDS isolation and
the test-side node in tests/ros_common.py)."""

from __future__ import annotations

import pytest
from recording_helpers import simulate_to
from ros_common import Probe, node_processes, ros_env  # noqa: F401  (fixtures)


@pytest.fixture
def ros(ros_env):
    c = Probe(ros_env[0], "recording_probe")
    yield c
    c.close()


@pytest.fixture(scope="session")
def offline_file(tmp_path_factory):
    """`railsim simulate --mcap` of a 50 ms run (dt 1e-5, default output rates)."""
    return simulate_to(tmp_path_factory.mktemp("offline") / "run.mcap")
