"""Closed-loop evaluation over ROS 2: sim_node (lockstep) + policy_node as separate processes.

    ros2 run ssrl_ros evaluate --checkpoint runs/<run>/checkpoints/latest.pt [--episodes 2] [--record run.mcap]

For every head j it calls ``/switch_task`` (served by policy_node; sim_node follows
``/active_task``), restarts the task (``/sim_node/reset``), and sums the rewards of the
next episodes from sim_node's ``episode`` events. Episode k after the restart resets
with ``seed + k``, as :func:`ssrl_core.evaluate.episode_returns` does, so with
``--compare-offline`` the two columns agree up to floating-point noise.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.srv import ChangeState
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from ssrl_core.checkpoint import load_checkpoint
from ssrl_core.evaluate import episode_returns, returns_table
from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.tasks import TaskSequence
from ssrl_ros.messages import counter_field, fields_from_msg
from ssrl_ros.qos import LATCHED, SENSOR, STREAM
from ssrl_ros.runtime import call_service, spin_until


class Evaluator(Node):
    """Drives the evaluation from outside the two nodes."""

    def __init__(self) -> None:
        super().__init__("ssrl_evaluator")
        self.ends: list[dict[str, str]] = []
        self.obs_task = -1
        self.transitions = 0
        self.recorded: dict[str, int] = {}
        self.create_subscription(DiagnosticStatus, "episode", self._on_episode, SENSOR)
        self.create_subscription(Float64MultiArray, "transition", self._on_transition, STREAM)
        self.create_subscription(DiagnosticStatus, "/recorder_node/status", self._on_recorder, LATCHED)
        self.create_subscription(Float64MultiArray, "observation", self._on_obs, LATCHED)
        self.switch = self.create_client(ChangeState, "switch_task")
        self.reset = self.create_client(Trigger, "/sim_node/reset")

    def _on_episode(self, msg: DiagnosticStatus) -> None:
        if msg.message == "end":
            self.ends.append({kv.key: kv.value for kv in msg.values})

    def _on_transition(self, msg: Float64MultiArray) -> None:
        self.transitions += 1

    def _on_recorder(self, msg: DiagnosticStatus) -> None:
        self.recorded = {kv.key: int(kv.value) for kv in msg.values}

    def _on_obs(self, msg: Float64MultiArray) -> None:
        try:
            task = counter_field(fields_from_msg(msg), "task")
        except ValueError:
            return
        if task is not None:
            self.obs_task = task

    def head_returns(self, task: int, episodes: int, timeout: float) -> list[float]:
        req = ChangeState.Request()
        req.transition.id = task
        if not call_service(self, self.switch, req).success:
            raise RuntimeError(f"/switch_task refused task {task}")
        spin_until(self, lambda: self.obs_task == task, timeout, f"sim_node to follow task {task}")
        start = json.loads(call_service(self, self.reset, Trigger.Request()).message)["episode"]
        def mine() -> list[dict[str, str]]:
            return [e for e in self.ends if int(e["episode"]) >= start and int(e["task"]) == task]
        spin_until(self, lambda: len(mine()) >= episodes, timeout, f"{episodes} episodes of task {task}")
        return [float(e["return"]) for e in mine()[:episodes]]


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ssrl_ros evaluate``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True, help="learner checkpoint file")
    parser.add_argument("--episodes", type=int, default=5, help="episodes per head (as ssrl evaluate)")
    parser.add_argument("--seed", type=int, default=None, help="reset seed (default: the learner's evaluation seed)")
    parser.add_argument("--max-episode-steps", type=int, default=None, help="horizon (default: the checkpoint's)")
    parser.add_argument("--record", default="", help="record the closed loop to this MCAP file")
    parser.add_argument("--compare-offline", action="store_true", help="also run the in-process evaluator")
    parser.add_argument("--json", action="store_true", help="print JSON (task name -> returns) instead of a table")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds allowed per head")
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        ck = load_checkpoint(args.checkpoint)
    except ValueError as exc:
        print(f"evaluate: error: {exc}", file=sys.stderr)
        return 2
    sequence = TaskSequence.from_dict(ck["sequence"])
    policy = MultiHeadPolicy.from_checkpoint_state(ck["policy"])
    seed = args.seed if args.seed is not None else int(ck["config"]["seed"]) * 1000
    horizon = args.max_episode_steps or int(ck["config"]["max_episode_steps"])
    here = Path(sys.argv[0]).resolve().parent
    tmp = tempfile.TemporaryDirectory()
    seq_file = Path(tmp.name) / "sequence.json"
    sequence.save(seq_file)
    procs = [
        subprocess.Popen([str(here / "sim_node"), "--ros-args", "-p", f"family:={sequence.family}", "-p", f"sequence_file:={seq_file}",
                          "-p", "serve_switch_task:=false", "-p", f"seed:={seed}", "-p", f"max_episode_steps:={horizon}",
                          "-p", "mode:=lockstep"]),
        subprocess.Popen([str(here / "policy_node"), "--ros-args", "-p", f"checkpoint:={args.checkpoint}",
                          "-p", "follow_learner:=false"]),
    ]
    if args.record:
        procs.append(subprocess.Popen([str(here / "recorder_node"), "--ros-args", "-p", f"output:={args.record}"]))
    rclpy.init()
    node = Evaluator()
    results: dict[str, dict] = {}
    status = 0
    try:
        if not node.switch.wait_for_service(timeout_sec=30.0) or not node.reset.wait_for_service(timeout_sec=30.0):
            raise TimeoutError("policy_node's /switch_task or sim_node's /sim_node/reset did not appear")
        if args.record:
            spin_until(node, lambda: node.recorded.get("/task_sequence", 0) >= 1, 30.0, "recorder_node to match sim_node")
        for task in policy.tasks:
            t = time.time()
            ros = node.head_returns(task, args.episodes, args.timeout)
            row = {"returns": ros, "mean": sum(ros) / len(ros), "seconds": round(time.time() - t, 2)}
            if args.compare_offline:
                t = time.time()
                off = episode_returns(policy.numpy_head(task), sequence.find(task), args.episodes, seed, horizon)
                row.update(offline_returns=off, offline_mean=sum(off) / len(off), offline_seconds=round(time.time() - t, 2))
            results[sequence.find(task).name] = row
        if args.record:
            seen = node.transitions
            spin_until(node, lambda: node.recorded.get("/transition", 0) >= seen, 60.0, "recorder_node to write the run")
    except (TimeoutError, RuntimeError) as exc:
        print(f"evaluate: error: {exc}", file=sys.stderr)
        status = 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        tmp.cleanup()
    print(json.dumps(results, indent=2) if args.json else returns_table(results))
    return status


if __name__ == "__main__":
    sys.exit(main())
