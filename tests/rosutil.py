"""Helpers for tests that drive real nodes in other processes."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

from rclpy.node import Node

from tests.conftest import node_executable


def start_node(install: Path, env: dict[str, str], name: str, *params: str, file_size_limit: int = 0,
               node_name: str = "") -> subprocess.Popen:
    """Start ``install/ssrl_ros/lib/ssrl_ros/<name>`` with ``-p`` parameters, output captured.

    ``node_name`` renames the node (``-r __node:=...``).
    ``file_size_limit`` (bytes) sets RLIMIT_FSIZE in the child: a write past it fails
    with EFBIG, which stands in for a full disk."""
    args = [str(node_executable(install, name)), "--ros-args"]
    for p in params:
        args += ["-p", p]
    if node_name:
        args += ["-r", f"__node:={node_name}"]

    def limit() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_limit, file_size_limit))

    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=limit if file_size_limit else None)


def stop(proc: subprocess.Popen, timeout: float = 15.0, sig: int = signal.SIGINT) -> str:
    """Signal a node process (Ctrl-C unless ``sig``), wait for it, and return its output."""
    if proc.poll() is None:
        proc.send_signal(sig)
    return wait_exit(proc, timeout, f"on {signal.Signals(sig).name}")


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


def wait_exit(proc: subprocess.Popen, timeout: float = 60.0, what: str = "by itself") -> str:
    """Wait for a node process to end (by itself unless told ``what``); its output. Killed after ``timeout`` s."""
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        raise AssertionError(f"process did not exit {what} within {timeout:.0f} s:\n{out}")
    return out
