"""policy_node: serves a learner checkpoint's multi-head policy, one task head at a time.

Topics:
  in  ``observation``        std_msgs/Float64MultiArray  sim_node's record: obs, task, episode, step
  out ``action``             std_msgs/Float64MultiArray  fields action (m), episode, step (the observation answered)
  out ``active_task``        lifecycle_msgs/State        the active head (latched); sim_node follows it
  in  ``learner/checkpoint`` std_msgs/String             a new checkpoint from learner_node: hot reload
Services:
  ``switch_task``  lifecycle_msgs/srv/ChangeState  transition.id = task index or transition.label = task name
  ``~/reload``     std_srvs/srv/Trigger            start loading the ``checkpoint`` file (or the last announced one)
  out ``~/reload_result`` std_msgs/String (latched)   outcome of each load: JSON {path, success, message}
  out ``serving_checkpoint`` std_msgs/String (latched) the checkpoint now acting: JSON {path, sha256, heads};
                                                   recorder_node stores it as the recording's driver

Inference is a NumPy forward pass (no autograd) on the executor thread; an observation
of another task than the active head (sent before the simulator followed a switch) is
not answered. Loading happens on a background thread and the new policy is swapped
in between two observations, so ``~/reload`` answers at once that loading started, and
the outcome follows on ``~/reload_result``. A checkpoint that fails to load, does not
match the observation/action sizes, or comes from another family or task sequence
(unless ``allow_other_sequence``) is refused and the old policy keeps running.
"""

from __future__ import annotations

import json
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from lifecycle_msgs.msg import State
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from ssrl_core.checkpoint import read_checkpoint
from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.tasks import TaskSequence
from ssrl_ros.messages import counter_field, fields_from_msg, record_msg
from ssrl_ros.qos import LATCHED, LATCHED_QUEUE, STREAM
from ssrl_ros.runtime import declare_parameters, run_node, task_interfaces

PARAMETERS = {
    "checkpoint": ("", "learner checkpoint to serve (e.g. runs/<run>/checkpoints/latest.pt); empty: wait for the learner"),
    "task_index": (-1, "initial head (-1: the first head of the checkpoint)"),
    "serve_switch_task": (True, "serve /switch_task and publish /active_task; false: follow /active_task of another node"),
    "follow_learner": (True, "hot-reload when learner_node announces a checkpoint on learner/checkpoint"),
    "allow_other_sequence": (False, "accept a reload from another family or task sequence than the served one"),
}


@dataclass(frozen=True)
class LoadedPolicy:
    """A checkpoint ready to serve."""

    path: str
    policy: MultiHeadPolicy
    sequence: TaskSequence
    heads: dict[int, Callable[[np.ndarray], np.ndarray]]
    sha256: str

    @staticmethod
    def load(path: str) -> "LoadedPolicy":
        """Read and check a checkpoint; ValueError naming the problem."""
        ck, digest = read_checkpoint(path)  # the digest is of the bytes loaded
        try:
            policy = MultiHeadPolicy.from_checkpoint_state(ck["policy"])
            sequence = TaskSequence.from_dict(ck["sequence"])
        except (KeyError, RuntimeError, TypeError) as exc:
            raise ValueError(f"{path}: malformed checkpoint: {type(exc).__name__}: {exc}") from None
        if not policy.tasks:
            raise ValueError(f"{path} holds no policy head")
        return LoadedPolicy(str(path), policy, sequence, {t: policy.numpy_head(t) for t in policy.tasks}, digest)


class PolicyNode(Node):
    """Answers every observation with the active head's action."""

    def __init__(self) -> None:
        super().__init__("policy_node")
        p = declare_parameters(self, PARAMETERS)
        self.current: LoadedPolicy | None = None
        self.pending: LoadedPolicy | None = None
        self.task = -1
        self.skipped = 0
        self._lock = threading.Lock()
        self._last_announced = ""
        self.allow_other_sequence = bool(p["allow_other_sequence"])
        self.pub_action = self.create_publisher(Float64MultiArray, "action", STREAM)
        self.pub_reload = self.create_publisher(String, "~/reload_result", LATCHED)
        self.pub_serving = self.create_publisher(String, "serving_checkpoint", LATCHED)
        self.create_subscription(Float64MultiArray, "observation", self._on_observation, LATCHED_QUEUE)
        self.create_service(Trigger, "~/reload", self._on_reload)
        self.pub_active = task_interfaces(self, p["serve_switch_task"], self._on_switch, self._on_active_task)
        if p["follow_learner"]:
            self.create_subscription(String, "learner/checkpoint", self._on_checkpoint_notice, LATCHED)
        if p["checkpoint"]:
            loaded = LoadedPolicy.load(p["checkpoint"])  # a bad start-up checkpoint is an error
            self.current = loaded
            self.task = int(p["task_index"]) if p["task_index"] >= 0 else loaded.policy.tasks[0]
            if self.task not in loaded.heads:
                raise ValueError(f"{p['checkpoint']} has no head for task {self.task}; heads: {loaded.policy.tasks}")
            self._announce()
            self._serving()
            self.get_logger().info(f"serving {loaded.path}: heads {loaded.policy.tasks}, active {self.task}")
        else:
            self.get_logger().info("no checkpoint yet: waiting for learner/checkpoint or ~/reload")

    # --- control loop ------------------------------------------------------------
    def _on_observation(self, msg: Float64MultiArray) -> None:
        self._take_pending()
        if self.current is None or self.task < 0:
            return
        try:
            fields = fields_from_msg(msg)
            obs = fields.get("obs", fields.get("data"))
            if obs is None or obs.shape != (self.current.policy.obs_dim,):
                raise ValueError(f"observation has {0 if obs is None else obs.size} values, the policy expects "
                                 f"{self.current.policy.obs_dim}")
            if not np.all(np.isfinite(obs)):
                raise ValueError("observation holds NaN or inf")
            obs_task = counter_field(fields, "task")
            episode, step = counter_field(fields, "episode"), counter_field(fields, "step")
        except ValueError as exc:
            self.skipped += 1
            self.get_logger().warn(f"skipped observation ({self.skipped} so far): {exc}", throttle_duration_sec=2.0)
            return
        if obs_task is not None and obs_task != self.task:
            return  # the simulator has not followed the switch yet
        action = self.current.heads[self.task](obs)
        if not np.all(np.isfinite(action)):
            self.get_logger().error("the policy produced a non-finite action; not published", throttle_duration_sec=2.0)
            return
        action = np.clip(action, -1.0, 1.0)
        out = [("action", action)]
        if episode is not None and step is not None:
            out += [("episode", np.array([episode])), ("step", np.array([step]))]
        self.pub_action.publish(record_msg(out))

    # --- task switching ----------------------------------------------------------
    def _take_pending(self) -> None:
        """Swap in a loaded policy; called between two observations (and before a switch, which may need its heads)."""
        with self._lock:
            if self.pending is not None:
                self.current, self.pending = self.pending, None
                self.get_logger().info(f"now serving {self.current.path}: heads {self.current.policy.tasks}")
                self._serving()

    def _serving(self) -> None:
        """Say which checkpoint acts now (latched), so a recording knows who drove the robot."""
        cur = self.current
        if cur is not None:
            self.pub_serving.publish(String(data=json.dumps({"path": str(Path(cur.path).resolve()), "sha256": cur.sha256,
                                                             "heads": list(cur.policy.tasks)})))

    def _announce(self) -> None:
        if self.pub_active is not None and self.current is not None:
            self.pub_active.publish(State(id=self.task, label=self.current.sequence.find(self.task).name))

    def _resolve(self, key: int | str) -> int:
        self._take_pending()
        if self.current is None:
            raise ValueError("no policy is loaded")
        task = self.current.sequence.find(key).index
        if task not in self.current.heads:
            raise ValueError(f"the checkpoint has no head for task {task}; heads: {self.current.policy.tasks}")
        return task

    def _on_switch(self, key: int | str) -> tuple[bool, str]:
        try:
            self.task = self._resolve(key)
        except ValueError as exc:
            return False, str(exc)
        self._announce()
        self.get_logger().info(f"switched to head {self.task}")
        return True, ""

    def _on_active_task(self, msg: State) -> None:
        try:
            self.task = self._resolve(msg.label or int(msg.id))
        except ValueError as exc:
            self.get_logger().warn(f"cannot follow active_task {msg.id} {msg.label!r}: {exc}", throttle_duration_sec=2.0)

    # --- hot reload --------------------------------------------------------------
    def _on_checkpoint_notice(self, msg: String) -> None:
        if msg.data and msg.data != self._last_announced:
            self._last_announced = msg.data
            self._load_in_background(msg.data)

    def _on_reload(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        path = self.get_parameter("checkpoint").value or self._last_announced
        if not path:
            response.success, response.message = False, "no checkpoint path: set the checkpoint parameter"
            return response
        self._load_in_background(path)
        response.success = True
        response.message = f"loading {path} in the background; the outcome follows on {self.resolve_topic_name('~/reload_result')}"
        return response

    def _load_in_background(self, path: str) -> None:
        threading.Thread(target=self._load, args=(path,), daemon=True, name="policy-loader").start()

    def _load(self, path: str) -> None:
        try:
            loaded = LoadedPolicy.load(path)
            cur = self.current
            if cur is not None and (loaded.policy.obs_dim, loaded.policy.act_dim) != (cur.policy.obs_dim, cur.policy.act_dim):
                raise ValueError(f"{path} is for observation/action sizes {(loaded.policy.obs_dim, loaded.policy.act_dim)}, "
                                 f"the running policy uses {(cur.policy.obs_dim, cur.policy.act_dim)}")
            why = "" if cur is None or self.allow_other_sequence else cur.sequence.differs_from(loaded.sequence)
            if why:
                raise ValueError(f"{path}: {why} (set allow_other_sequence to load it anyway)")
            if self.task >= 0 and self.task not in loaded.heads:
                raise ValueError(f"{path} has no head for the active task {self.task}")
        except ValueError as exc:
            self.get_logger().error(f"refused checkpoint, the old policy keeps running: {exc}")
            self._report_load(path, False, f"refused: {exc}")
            return
        with self._lock:
            self.pending = loaded
            if self.current is None:
                self.current, self.pending = loaded, None
                self.task = self.task if self.task >= 0 else loaded.policy.tasks[0]
                self._announce()
                self._serving()
        self.get_logger().info(f"loaded {path}; it takes over at the next observation")
        self._report_load(path, True, f"heads {loaded.policy.tasks}; takes over at the next observation")

    def _report_load(self, path: str, success: bool, message: str) -> None:
        try:
            self.pub_reload.publish(String(data=json.dumps({"path": path, "success": success, "message": message})))
        except Exception:  # the node is shutting down
            pass


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ssrl_ros policy_node``."""
    return run_node(PolicyNode, "policy_node", args)

if __name__ == "__main__":
    sys.exit(main())
