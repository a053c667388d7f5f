"""Shared fixtures. ROS traffic stays on loopback in a domain of its own per run."""

from __future__ import annotations

import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(30, 99)))

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory) -> Path:
    """Build the package with colcon, as a user would, and return the install folder."""
    base = tmp_path_factory.mktemp("colcon")
    colcon = Path(sys.executable).with_name("colcon")
    subprocess.run(
        [str(colcon), "--log-base", str(base / "log"), "build", "--base-paths", str(REPO),
         "--build-base", str(base / "build"), "--install-base", str(base / "install")],
        check=True, cwd=base, capture_output=True, text=True, timeout=300,
    )
    return base / "install"


@pytest.fixture(scope="session")
def ros_env(colcon_install) -> dict[str, str]:
    """Environment in which ``install/ssrl_ros/lib/ssrl_ros/<node>`` runs as ``ros2 run`` would run it."""
    site = next((colcon_install / "ssrl_ros" / "lib").glob("python3*/site-packages"))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")])
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def client():
    """A ROS node in the test process, to drive and watch the nodes under test."""
    import rclpy
    from rclpy.node import Node

    rclpy.init()
    node = Node("test_client")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def node_executable(install: Path, name: str) -> Path:
    """Path that ``ros2 run ssrl_ros <name>`` executes."""
    return install / "ssrl_ros" / "lib" / "ssrl_ros" / name
