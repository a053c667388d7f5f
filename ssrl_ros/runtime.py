"""What every node and ROS client of this package shares: the main loop and waiting with timeouts."""

from __future__ import annotations

import sys
import time
from typing import Any, Callable

import rclpy
import rclpy.signals
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


class NodeFailure(RuntimeError):
    """Raised by a node (after logging why) to end itself with exit status 1, cleaning up first."""


def run_node(make: Callable[[], Node], name: str, args: list[str] | None = None,
             on_exit: Callable[[Node], None] | None = None) -> int:
    """Init rclpy, spin the node ``make()`` until SIGINT, SIGTERM or shutdown, clean up; exit code.

    SIGINT and SIGTERM (what systemd, docker and launch send) behave the same: the spin
    loop ends, ``on_exit`` runs while the context is still valid (so it may publish and
    flush), and the exit status is 0. A second signal during clean-up ends the process.
    rclpy's own handlers are not installed: they shut the context down under running
    timers, whose next publish then fails. A ValueError while building the node (a bad
    parameter) is printed as one line and gives 2; a :class:`NodeFailure` gives 1.
    """
    import signal

    stop: list[int] = []

    def request_stop(signum: int, frame: Any) -> None:
        stop.append(signum)

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = None
    status = 0
    try:
        node = make()
        executor = rclpy.get_global_executor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)  # a signal is seen within 0.1 s
    except ExternalShutdownException:
        pass
    except NodeFailure:
        status = 1
    except ValueError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        status = 2
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            try:
                if on_exit is not None:
                    on_exit(node)
            except NodeFailure:
                status = 1
            finally:
                node.destroy_node()
        rclpy.try_shutdown()
    return status


def spin_until(node: Node, cond: Callable[[], bool], timeout: float, what: str) -> None:
    """Spin ``node`` until ``cond()`` holds; TimeoutError naming ``what`` after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        rclpy.spin_once(node, timeout_sec=0.05)


def call_service(node: Node, client: Any, request: Any, timeout: float = 10.0) -> Any:
    """Call a service from ``node`` and return the response; TimeoutError when it does not answer."""
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done():
        raise TimeoutError(f"service {client.srv_name} did not answer within {timeout:.0f} s")
    return future.result()


def task_interfaces(node: Node, serve: bool, on_switch: Callable[[Any], tuple[bool, str]],
                    on_follow: Callable[[Any], None]) -> Any:
    """The /switch_task + /active_task pair, served or followed; returns the active_task publisher (or None).

    Serving: ``switch_task`` (lifecycle_msgs/srv/ChangeState) calls ``on_switch(key)``, where
    the key is ``transition.label`` when set, else ``transition.id``, and answers its
    (success, reason); a refusal is logged. Following: ``on_follow(msg)`` gets each
    lifecycle_msgs/State on ``active_task``.
    """
    from lifecycle_msgs.msg import State
    from lifecycle_msgs.srv import ChangeState

    from ssrl_ros.qos import LATCHED

    if not serve:
        node.create_subscription(State, "active_task", on_follow, LATCHED)
        return None

    def serve_switch(request: Any, response: Any) -> Any:
        ok, reason = on_switch(request.transition.label or int(request.transition.id))
        if not ok:
            node.get_logger().warn(f"/switch_task refused: {reason}")
        response.success = ok
        return response

    node.create_service(ChangeState, "switch_task", serve_switch)
    _warn_on_other_servers(node, node.resolve_service_name("switch_task"))
    return node.create_publisher(State, "active_task", LATCHED)


def _warn_on_other_servers(node: Node, service: str, period: float = 1.0) -> None:
    """Warn (every 10 s while it lasts) when another node serves ``service`` too: both would obey every switch."""

    def check() -> None:
        if node.count_services(service) <= 1:
            return
        others = []
        for name, ns in node.get_node_names_and_namespaces():
            full = f"{ns.rstrip('/')}/{name}"
            if full == node.get_fully_qualified_name():
                continue
            try:
                served = node.get_service_names_and_types_by_node(name, ns)
            except Exception:  # the other node left meanwhile
                continue
            if any(srv == service for srv, _ in served):
                others.append(full)
        node.get_logger().warn(
            f"another node also serves {service} ({', '.join(others) or 'unknown'}): both obey every switch; "
            "run all but one with serve_switch_task:=false", throttle_duration_sec=10.0)

    node.create_timer(period, check)


def declare_parameters(node: Node, table: dict[str, tuple[Any, str]]) -> dict[str, Any]:
    """Declare every ``name: (default, description)`` of ``table`` on ``node``; return their values."""
    from rcl_interfaces.msg import ParameterDescriptor

    for name, (default, text) in table.items():
        node.declare_parameter(name, default, ParameterDescriptor(description=text))
    return {name: node.get_parameter(name).value for name in table}
