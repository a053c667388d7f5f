"""sim_node: a MuJoCo robot of one task family as a ROS 2 node.

Topics (relative names; remap or namespace as usual):
  in  ``action``        std_msgs/Float64MultiArray  one value per actuator in [-1, 1], optionally followed by
                        the ``episode, step`` of the observation it answers (then stale actions are dropped)
  out ``observation``   std_msgs/Float64MultiArray  fields obs (n), task, episode, step (latched, depth 1); in
                        lockstep sent again after ``resend_period`` s without a valid action
  out ``transition``    std_msgs/Float64MultiArray  (s, a, r, s', terminated, truncated, task, episode, step)
  out ``reward``        std_msgs/Float64            reward of the last step
  out ``joint_states``  sensor_msgs/JointState      joint positions, velocities, actuator efforts
  out ``episode``       diagnostic_msgs/DiagnosticStatus  ``start`` / ``end`` events with return and length
  out ``task_sequence`` std_msgs/String             the task sequence as JSON (latched)
  out ``sim_settings``  std_msgs/String             this node's parameters, dimensions and MuJoCo version as JSON
                        (latched; recorder_node stores it as the recording's provenance)
  out/in ``active_task`` lifecycle_msgs/State       id = task index, label = task name (latched)
Services:
  ``switch_task``  lifecycle_msgs/srv/ChangeState   transition.id = task index, transition.label = task name
  ``~/reset``      std_srvs/srv/Trigger             start the active task over (next episode seeded seed + 0)
"""

from __future__ import annotations

import json
import sys
import time

import mujoco
import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from lifecycle_msgs.msg import State
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String
from std_srvs.srv import Trigger

from ssrl_core.sim import Simulator, StaleAction, StepResult
from ssrl_core.tasks import TaskSequence, sample_sequence
from ssrl_ros.messages import counter_field, fields_from_msg, record_msg, transition_msg
from ssrl_ros.qos import LATCHED, SENSOR, STREAM
from ssrl_ros.runtime import declare_parameters, run_node, task_interfaces

MODES = ("lockstep", "realtime")

PARAMETERS = {
    "family": ("cheetah-vel", "task family: ant-dir, cheetah-vel or walker-dir"),
    "task_index": (0, "initial task index in the sequence"),
    "sequence_seed": (0, "seed the 5-task sequence is drawn from (ignored when sequence_file is set)"),
    "n_tasks": (5, "number of tasks in the sequence"),
    "sequence_file": ("", "JSON task sequence (e.g. bags/cheetah-vel/sequence.json); overrides sequence_seed"),
    "mode": ("lockstep", "lockstep: one physics step per received action; realtime: step at the control rate holding the last action"),
    "max_episode_steps": (1000, "episode horizon (truncation)"),
    "seed": (0, "base seed of episode resets (the k-th episode since a switch or restart uses seed + k)"),
    "serve_switch_task": (True, "serve /switch_task and publish /active_task; false: follow /active_task of another node"),
    "publish_joint_states": (True, "publish sensor_msgs/JointState every step"),
    "resend_period": (1.0, "lockstep: publish the observation again when no valid action came for this many seconds "
                           "(a lost message never stalls the loop; 0 disables)"),
}


class SimNode(Node):
    """Wraps one :class:`~ssrl_core.sim.Simulator` (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("sim_node")
        p = declare_parameters(self, PARAMETERS)
        if p["mode"] not in MODES:
            raise ValueError(f"parameter mode must be one of {MODES}, got {p['mode']!r}")
        sequence = (TaskSequence.load(p["sequence_file"]) if p["sequence_file"]
                    else sample_sequence(p["family"], p["sequence_seed"], p["n_tasks"]))
        if sequence.family != p["family"]:
            self.get_logger().warn(f"sequence_file is of family {sequence.family}; using it instead of {p['family']}")
        self.sim = Simulator(sequence, p["task_index"], p["seed"], p["max_episode_steps"])
        self.mode = p["mode"]
        self.publish_joints = bool(p["publish_joint_states"])
        self.rejected = 0
        self._held = np.zeros(self.sim.act_dim)

        self.pub_obs = self.create_publisher(Float64MultiArray, "observation", LATCHED)
        self.pub_transition = self.create_publisher(Float64MultiArray, "transition", STREAM)
        self.pub_reward = self.create_publisher(Float64, "reward", SENSOR)
        self.pub_joints = self.create_publisher(JointState, "joint_states", SENSOR)
        self.pub_episode = self.create_publisher(DiagnosticStatus, "episode", SENSOR)
        self.pub_sequence = self.create_publisher(String, "task_sequence", LATCHED)
        self.pub_settings = self.create_publisher(String, "sim_settings", LATCHED)
        self.create_subscription(Float64MultiArray, "action", self._on_action, STREAM)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.pub_active = task_interfaces(self, p["serve_switch_task"], self._on_switch, self._on_active_task)
        if self.mode == "realtime":
            self.create_timer(self.sim.env.dt, self._on_tick)
        self.resend_period = float(p["resend_period"])
        if not self.resend_period >= 0:
            raise ValueError(f"resend_period must be >= 0 seconds, got {p['resend_period']}")
        self._obs_sent = time.monotonic()
        self.resent = 0
        if self.mode == "lockstep" and self.resend_period > 0:
            self.create_timer(self.resend_period / 2, self._resend)

        self.pub_sequence.publish(String(data=sequence.to_json()))
        self.pub_settings.publish(String(data=json.dumps(self._settings(p))))
        self._announce_task()
        self._publish_start()
        self.get_logger().info(
            f"{self.mode} simulation of {self.sim.task.describe()}; {len(sequence)} tasks "
            f"(obs {self.sim.obs_dim}, action {self.sim.act_dim}, dt {self.sim.env.dt:.3f} s)")

    def _settings(self, parameters: dict) -> dict:
        """What a recording needs to say where it came from (published once, latched)."""
        return {"node": self.get_fully_qualified_name(), "parameters": dict(parameters), "mujoco": mujoco.__version__,
                "obs_dim": self.sim.obs_dim, "act_dim": self.sim.act_dim, "dt": self.sim.env.dt}

    # --- inputs -----------------------------------------------------------------
    def _on_action(self, msg: Float64MultiArray) -> None:
        try:
            fields = fields_from_msg(msg)
            episode, step = counter_field(fields, "episode"), counter_field(fields, "step")
            if episode is not None and step is not None:
                self.sim.check_current(episode, step)
            action = self.sim.check_action(fields.get("action", fields.get("data")))
        except StaleAction as exc:
            self.get_logger().debug(f"dropped stale action: {exc}")
            return
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().warn(f"rejected action ({self.rejected} so far): {exc}", throttle_duration_sec=2.0)
            return
        if self.mode == "lockstep":
            self._publish_step(self.sim.step(action))
        else:
            self._held = action

    def _resend(self) -> None:
        """Lockstep: the observation again if no valid action answered it (it or its action was lost)."""
        if time.monotonic() - self._obs_sent >= self.resend_period:
            self.resent += 1
            self.get_logger().debug(f"no action for {self.resend_period:.1f} s; observation sent again ({self.resent} so far)")
            self._publish_obs()

    def _on_tick(self) -> None:
        self._publish_step(self.sim.step(self._held))

    def _on_switch(self, key: int | str) -> tuple[bool, str]:
        try:
            self._switch(key)
        except ValueError as exc:
            return False, str(exc)
        return True, ""

    def _on_active_task(self, msg: State) -> None:
        if msg.id == self.sim.task.index and msg.label == self.sim.task.name:
            return
        try:
            self._switch(msg.label or int(msg.id))
        except ValueError as exc:
            self.get_logger().warn(f"cannot follow active_task {msg.id} {msg.label!r}: {exc}", throttle_duration_sec=2.0)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.sim.restart()
        self._held = np.zeros(self.sim.act_dim)
        self._publish_start()
        response.success = True
        response.message = json.dumps({"episode": self.sim.episode, "task": self.sim.task.index, "name": self.sim.task.name})
        return response

    # --- outputs ----------------------------------------------------------------
    def _switch(self, key: int | str) -> None:
        task = self.sim.switch(key)
        self._held = np.zeros(self.sim.act_dim)
        self.get_logger().info(f"switched to {task.describe()}")
        self._announce_task()
        self._publish_start()

    def _announce_task(self) -> None:
        if self.pub_active is not None:
            self.pub_active.publish(State(id=self.sim.task.index, label=self.sim.task.name))

    def _event(self, what: str, **values: object) -> None:
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name="episode", message=what, hardware_id=self.get_name())
        status.values = [KeyValue(key=k, value=str(v)) for k, v in
                         {"episode": self.sim.episode, "task": self.sim.task.index, **values}.items()]
        self.pub_episode.publish(status)

    def _publish_start(self) -> None:
        self._event("start")
        self._publish_state()

    def _publish_state(self) -> None:
        if self.publish_joints:
            names, pos, vel, effort = self.sim.joint_state()
            js = JointState(name=names, position=pos.tolist(), velocity=vel.tolist(), effort=effort.tolist())
            js.header.stamp = self.get_clock().now().to_msg()
            self.pub_joints.publish(js)
        self._publish_obs()

    def _publish_obs(self) -> None:
        self.pub_obs.publish(record_msg(self.sim.observation_record()))
        self._obs_sent = time.monotonic()

    def _publish_step(self, result: StepResult) -> None:
        t = result.transition
        self.pub_transition.publish(transition_msg(t))
        self.pub_reward.publish(Float64(data=t.reward))
        if result.episode_done:
            self._event("end", episode=t.episode, task=t.task, **{"return": result.episode_return},
                        length=t.step + 1, terminated=t.terminated, truncated=t.truncated)
            self._event("start")
        self._publish_state()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ssrl_ros sim_node``."""
    return run_node(SimNode, "sim_node", args)

if __name__ == "__main__":
    sys.exit(main())
