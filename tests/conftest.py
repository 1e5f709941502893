"""Shared fixtures for the cross-package and topic-level tests."""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def ros_env():
    """Environment for child processes: loopback-only DDS, the run's own domain, checked fields."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("ROS_DOMAIN_ID", "42")
    env["ROS_PYTHON_CHECK_FIELDS"] = "1"
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    return env


@pytest.fixture
def group(tmp_path, ros_env):
    from quad_bringup.process_group import ProcessGroup

    g = ProcessGroup(tmp_path / "logs", env=ros_env)
    yield g
    g.stop_all()


@pytest.fixture
def probe():
    from quad_bringup.testing import probe as _probe

    with _probe() as p:
        yield p


