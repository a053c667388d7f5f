"""recorder_node: records sim_node's topics to a ROS 2 MCAP dataset file.

Messages are taken serialised (CDR) from the middleware and written unchanged with
:class:`ssrl_core.bag.BagWriter`, so the file reads back with ``ros2 bag``, rosbags
and :func:`ssrl_core.bag.iter_transitions`. The file is finished (summary and footer)
when the node stops, on Ctrl-C or SIGTERM. Chunks are handed to the OS every
``flush_period`` seconds, so a crash or a full disk loses at most that much: on a write
error the node logs one error, finishes a readable file of every complete chunk
(:meth:`BagWriter.salvage`) and exits with status 1. An existing ``output`` is never
replaced unless ``overwrite`` is true, and a second recorder of the same file is refused.
``~/status`` (diagnostic_msgs/DiagnosticStatus, latched) reports how many messages of
each topic were written so far. The file's ``driver`` metadata names who drove the robot:
every checkpoint policy_node announced on ``serving_checkpoint`` (path and SHA-256), or
``external`` when none did; its ``simulator`` metadata holds each distinct ``sim_settings``
sim_node published (its parameters and MuJoCo version; several after a restart with other
settings), or ``unknown`` when none came.
"""

from __future__ import annotations

import json
import sys

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from lifecycle_msgs.msg import State
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String

from ssrl_core.bag import BagWriter, read_info
from ssrl_ros.qos import LATCHED, STREAM
from ssrl_ros.runtime import NodeFailure, declare_parameters, run_node

TOPIC_TYPES = {
    "transition": (Float64MultiArray, "std_msgs/msg/Float64MultiArray"),
    "observation": (Float64MultiArray, "std_msgs/msg/Float64MultiArray"),
    "action": (Float64MultiArray, "std_msgs/msg/Float64MultiArray"),
    "reward": (Float64, "std_msgs/msg/Float64"),
    "joint_states": (JointState, "sensor_msgs/msg/JointState"),
    "episode": (DiagnosticStatus, "diagnostic_msgs/msg/DiagnosticStatus"),
    "active_task": (State, "lifecycle_msgs/msg/State"),
    "task_sequence": (String, "std_msgs/msg/String"),
    "serving_checkpoint": (String, "std_msgs/msg/String"),
    "sim_settings": (String, "std_msgs/msg/String"),
}
_LATCHED_TOPICS = ("active_task", "task_sequence", "observation", "serving_checkpoint", "sim_settings")

PARAMETERS = {
    "output": ("recording.mcap", "MCAP file to write"),
    "topics": (["transition", "action", "joint_states", "episode", "active_task", "task_sequence", "serving_checkpoint",
                "sim_settings"],
               f"topics to record, of: {', '.join(TOPIC_TYPES)}"),
    "quality": ("", "dataset quality tag stored in the metadata (e.g. mr, m)"),
    "overwrite": (False, "replace an existing output file (otherwise the node refuses to start)"),
    "flush_period": (1.0, "seconds between flushes of the chunk in progress (at most this much is lost on a crash)"),
}


class RecorderNode(Node):
    """Subscribes (raw) to the listed topics and writes every message to one MCAP file."""

    def __init__(self) -> None:
        super().__init__("recorder_node")
        p = declare_parameters(self, PARAMETERS)
        topics = list(p["topics"])
        unknown = [t for t in topics if t not in TOPIC_TYPES]
        if unknown:
            raise ValueError(f"cannot record topic(s) {unknown}; known: {', '.join(TOPIC_TYPES)}")
        self.output = p["output"]
        self.quality = p["quality"]
        if not p["flush_period"] > 0:
            raise ValueError(f"flush_period must be > 0 seconds, got {p['flush_period']}")
        self.writer = BagWriter(self.output, {"recorder": "recorder_node"}, overwrite=bool(p["overwrite"]))
        self.failed = ""
        self.sequence_json = ""
        self.drivers: list[dict] = []  # each checkpoint policy_node announced as acting, in order
        self.simulators: list[dict] = []  # each distinct sim_settings, in order
        self.counts = {self.resolve_topic_name(t): 0 for t in topics}
        self._reported: dict[str, int] = {}
        self.pub_status = self.create_publisher(DiagnosticStatus, "~/status", LATCHED)
        self.create_timer(0.2, self._report)
        self.create_timer(float(p["flush_period"]), lambda: self._guarded(self.writer.flush))
        for topic in topics:
            msg_type, type_name = TOPIC_TYPES[topic]
            resolved = self.resolve_topic_name(topic)
            qos = LATCHED if topic in _LATCHED_TOPICS else STREAM
            self.create_subscription(msg_type, topic, self._writer_for(resolved, type_name, topic), qos, raw=True)
        self.get_logger().info(f"recording {', '.join(topics)} to {self.output}")

    def _writer_for(self, resolved: str, type_name: str, topic: str):
        def write(raw: bytes) -> None:
            self._guarded(lambda: self.writer.write_raw(resolved, type_name, raw, self.get_clock().now().nanoseconds))
            self.counts[resolved] += 1
            if topic == "task_sequence":
                self.sequence_json = deserialize_message(raw, String).data
            elif topic == "serving_checkpoint":
                self._note_driver(deserialize_message(raw, String).data)
            elif topic == "sim_settings":
                self._note_simulator(deserialize_message(raw, String).data)
        return write

    def _note_simulator(self, text: str) -> None:
        try:
            settings = json.loads(text)
            if not isinstance(settings, dict):
                raise ValueError
        except ValueError:
            self.get_logger().warn("sim_settings message is not a JSON object; not stored", throttle_duration_sec=5.0)
            return
        if settings not in self.simulators:
            self.simulators.append(settings)

    def _note_driver(self, text: str) -> None:
        try:
            driver = json.loads(text)
            entry = {"path": str(driver["path"]), "sha256": str(driver["sha256"])}
        except (ValueError, KeyError, TypeError):
            self.get_logger().warn("serving_checkpoint message is not {path, sha256}; not stored", throttle_duration_sec=5.0)
            return
        if entry not in self.drivers:
            self.drivers.append(entry)

    def _guarded(self, op) -> None:
        """Run one write; a failing one (disk full, file too large) ends the recording with status 1."""
        if self.failed:
            raise NodeFailure(self.failed)
        try:
            op()
        except OSError as exc:
            self.failed = f"writing {self.writer.part} failed: {exc.strerror or exc}"
            self.get_logger().error(f"{self.failed}; stopping, and keeping every complete chunk in {self.output}")
            raise NodeFailure(self.failed) from None

    def _report(self) -> None:
        """Publish the per-topic message counts (latched) when they changed."""
        if self.counts == self._reported:
            return
        self._reported = dict(self.counts)
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name="recorder", message=self.output, hardware_id=self.get_name())
        status.values = [KeyValue(key=topic, value=str(n)) for topic, n in self.counts.items()]
        self.pub_status.publish(status)

    def finish(self) -> None:
        """Close the file with its metadata; safe to call twice."""
        dataset = {"recorder": "recorder_node", "quality": self.quality,
                   "driver": json.dumps(self.drivers) if self.drivers else "external",
                   "simulator": json.dumps(self.simulators) if self.simulators else "unknown"}
        if self.sequence_json:
            try:
                seq = json.loads(self.sequence_json)
                dataset.update(family=seq["family"], sequence=self.sequence_json)
            except (ValueError, KeyError):
                self.get_logger().warn("task_sequence message is not a task sequence; not stored")
        if not self.failed:
            try:
                self.writer.close(dataset=dataset)
                self.get_logger().info(f"wrote {self.writer.n_messages} messages ({self.writer.n_transitions} transitions) "
                                       f"to {self.output}")
                return
            except OSError as exc:
                self.failed = f"finishing {self.writer.part} failed: {exc.strerror or exc}"
                self.get_logger().error(self.failed)
            except ValueError as exc:  # the output appeared meanwhile; the recording stays in its .part file
                self.get_logger().error(str(exc))
                raise NodeFailure(str(exc)) from None
        try:
            self.writer.salvage(dataset)
        except ValueError as exc:
            self.get_logger().error(str(exc))
            return
        found = read_info(self.output).summary.get("n_transitions", "?")
        self.get_logger().error(f"kept {found} transitions of the complete chunks in {self.output} (a readable file)")


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ssrl_ros recorder_node``."""
    return run_node(RecorderNode, "recorder_node", args, on_exit=lambda node: node.finish())

if __name__ == "__main__":
    sys.exit(main())
