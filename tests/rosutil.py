"""Helpers for tests that drive real nodes in other processes (waits with timeouts)."""

from __future__ import annotations

import signal
import subprocess
import time
from typing import Callable

import rclpy
from rclpy.node import Node


def spin_until(node: Node, cond: Callable[[], bool], timeout: float, what: str) -> None:
    """Spin ``node`` until ``cond()`` holds; fail naming ``what`` after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        rclpy.spin_once(node, timeout_sec=0.05)


def call(node: Node, client, request, timeout: float = 10.0):
    """Call a service and return its response."""
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done():
        raise TimeoutError(f"service {client.srv_name} did not answer in {timeout} s")
    return future.result()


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
