"""Helpers for tests that drive real nodes in other processes."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

from rclpy.node import Node

from tests.conftest import node_executable


def start_node(install: Path, env: dict[str, str], name: str, *params: str) -> subprocess.Popen:
    """Start ``install/ssrl_ros/lib/ssrl_ros/<name>`` with ``-p`` parameters, output captured."""
    args = [str(node_executable(install, name)), "--ros-args"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop(proc: subprocess.Popen, timeout: float = 15.0) -> str:
    """Ctrl-C a node process, wait for it, and return its output."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        raise AssertionError(f"process did not exit on SIGINT:\n{out}")
    return out


class RecorderWatch:
    """Follows recorder_node's ``/recorder_node/status`` message counts."""

    def __init__(self, node: Node):
        from diagnostic_msgs.msg import DiagnosticStatus

        from ssrl_ros.qos import LATCHED

        self.counts: dict[str, int] = {}
        node.create_subscription(DiagnosticStatus, "/recorder_node/status", self._on, LATCHED)

    def _on(self, msg) -> None:
        self.counts = {kv.key: int(kv.value) for kv in msg.values}

    def count(self, topic: str) -> int:
        return self.counts.get(topic, 0)
