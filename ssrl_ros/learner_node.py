"""learner_node: runs the continual offline learner on MCAP task bags as a ROS 2 node.

Training runs on a worker thread, so the node keeps serving while it learns.

Publishes:
  ``/diagnostics``         diagnostic_msgs/DiagnosticArray  one status per event (phase start/end, evaluation, checkpoint)
  ``learner/checkpoint``   std_msgs/String (latched)        path of the newest complete checkpoint, after every finished task
Services:
  ``~/status``  std_srvs/srv/Trigger   current task, phase and last event
  ``~/start``   std_srvs/srv/Trigger   start training (when ``autostart`` is false)
  ``~/stop``    std_srvs/srv/Trigger   stop after the current update; the last complete checkpoint stays
Ctrl-C stops the same way and waits for the worker thread.
"""

from __future__ import annotations

import json
import sys
import threading
from pathlib import Path
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ssrl_core.bag import folder_family
from ssrl_core.config import DEVICE_CHOICES, METHODS, LearnConfig, default_run_dir
from ssrl_core.continual import ContinualLearner

from ssrl_ros.qos import LATCHED, SENSOR
from ssrl_ros.runtime import declare_parameters, run_node

PARAMETERS = {
    "bags": ("bags/cheetah-vel/mr", "folder with task-<i>.mcap of one family and quality"),
    "method": ("ss-rl", f"{', '.join(METHODS[:-1])} or {METHODS[-1]} (variants, not the paper's)"),
    "scale": ("bench", "budget preset: smoke, bench or paper"),
    "seed": (0, "seed of the run"),
    "steps": (0, "phase-1 updates per task (0: the scale's default)"),
    "lambda_r": (-1.0, "weight of the replay term of Eq. 13 (negative: the scale's default)"),
    "run_dir": ("", "where checkpoints and results go (default runs/<family>-<quality>-<method>-<scale>-seed<seed>, as ssrl learn)"),
    "autostart": (True, "start training at once; otherwise wait for ~/start"),
    "device": ("auto", f"where to compute: {DEVICE_CHOICES}"),
    "recordings": ("", "comma-separated recorder_node files to learn from instead of bags (built with ssrl dataset into "
                       "<run_dir>/datasets/; a finished run continues with the new tasks they add)"),
}


def learn_config(p: dict[str, Any], family: str) -> LearnConfig:
    """Map the node's parameters and the data's task family to the learner's config (the one place that does)."""
    overrides: dict[str, Any] = {"method": p["method"], "seed": int(p["seed"])}
    if int(p["steps"]) > 0:
        overrides["steps"] = int(p["steps"])
    if float(p["lambda_r"]) >= 0:
        overrides["lambda_r"] = float(p["lambda_r"])
    return LearnConfig.for_scale(p["scale"], family, **overrides).validate()


class LearnerNode(Node):
    """Wraps one :class:`~ssrl_core.continual.ContinualLearner` on a worker thread."""

    def __init__(self) -> None:
        super().__init__("learner_node")
        p = declare_parameters(self, PARAMETERS)
        learn_config(p, "cheetah-vel")  # refuses a bad method or scale before a dataset is built
        recordings = [r.strip() for r in str(p["recordings"]).split(",") if r.strip()]
        source = "recordings/recorded" if recordings else p["bags"]  # names the default run directory
        run_dir = p["run_dir"] or default_run_dir(source, p["method"], p["scale"], int(p["seed"]))
        if recordings:
            p["bags"] = str(self._dataset(recordings, Path(run_dir)))
        cfg = learn_config(p, folder_family(p["bags"]))
        self._stop = threading.Event()
        self.learner = ContinualLearner(p["bags"], run_dir, cfg, on_event=self._on_event, should_stop=self._stop.is_set,
                                        progress=False, device=str(p["device"]))
        self.run_dir = Path(run_dir)
        self.state = {"task": -1, "phase": 0, "event": "idle"}
        self.result: dict[str, Any] | None = None
        self.error: str | None = None
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", SENSOR)
        self.pub_ckpt = self.create_publisher(String, "learner/checkpoint", LATCHED)
        self.create_service(Trigger, "~/status", self._on_status)
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self.worker: threading.Thread | None = None
        self.get_logger().info(f"{cfg.method} on {p['bags']} ({self.learner.sequence.family}, {len(self.learner.sequence)} tasks), "
                               f"scale {p['scale']}, run dir {run_dir}")
        if p["autostart"]:
            self.start()

    def _dataset(self, recordings: list[str], run_dir: Path) -> Path:
        """The dataset folder of ``recordings`` (built once, then reused): ``<run_dir>/datasets/<content hash>``."""
        import hashlib

        from ssrl_core.dataset import build_dataset, file_sha256

        for path in recordings:
            if not Path(path).is_file():
                raise ValueError(f"{path}: no such recording")
        digests = [file_sha256(path) for path in recordings]  # once each: the folder's name and the provenance
        h = hashlib.sha256()
        for d in digests:
            h.update(bytes.fromhex(d))
        folder = run_dir / "datasets" / h.hexdigest()[:12]
        if (folder / "sequence.json").exists():
            self.get_logger().info(f"recordings already built into {folder}")
            return folder
        report = build_dataset(recordings, folder, digests=digests)
        for name, t in report["tasks"].items():
            self.get_logger().info(f"dataset {folder}: {name} (recorded as {t['recorded_as']}): {t['transitions']} "
                                   f"transitions, {t['episodes']} episodes, mean return {t['return_mean']:.1f}")
        return folder

    def start(self) -> bool:
        """Start the worker thread once."""
        if self.worker is not None:
            return False
        self.worker = threading.Thread(target=self._work, name="learner", daemon=True)
        self.worker.start()
        return True

    def stop(self, timeout: float | None = None) -> None:
        """Ask the learner to stop and wait for the worker."""
        self._stop.set()
        if self.worker is not None:
            self.worker.join(timeout)

    def _work(self) -> None:
        try:
            self.result = self.learner.run()
        except Exception as exc:  # reported, not raised: the node keeps serving
            self.error = f"{type(exc).__name__}: {exc}"
            self._log("error", f"training failed: {self.error}")
            self._publish("error", {"error": self.error}, DiagnosticStatus.ERROR)

    def _log(self, level: str, text: str) -> None:
        try:
            getattr(self.get_logger(), level)(text)
        except Exception:  # the context is gone during shutdown
            pass

    def _publish(self, kind: str, info: dict[str, Any], level: int = DiagnosticStatus.OK) -> None:
        status = DiagnosticStatus(level=level, name=f"learner_node: {kind}", hardware_id=self.get_name(),
                                  message=f"task {self.state['task']} phase {self.state['phase']}: {kind}")
        status.values = [KeyValue(key=k, value=v if isinstance(v, str) else json.dumps(v)) for k, v in info.items()]
        msg = DiagnosticArray(status=[status])
        try:
            msg.header.stamp = self.get_clock().now().to_msg()
            self.pub_diag.publish(msg)
        except Exception:
            pass

    def _on_event(self, kind: str, info: dict[str, Any]) -> None:
        self.state.update({k: info[k] for k in ("task", "phase") if k in info}, event=kind)
        self._publish(kind, info)
        if kind in ("phase_end", "evaluation", "done"):
            self._log("info", f"{kind}: {info}")
        if kind == "checkpoint" and info.get("phase") == 3:
            try:
                self.pub_ckpt.publish(String(data=str(Path(info["path"]).resolve())))
            except Exception:
                pass

    def _on_status(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self.error is None
        done = self.result is not None and not self.result.get("stopped")
        response.message = json.dumps({**self.state, "running": bool(self.worker and self.worker.is_alive()),
                                       "done": done, "error": self.error})
        return response

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self.start()
        response.message = "started" if response.success else "already started"
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._stop.set()
        response.success = True
        response.message = "stopping after the current update"
        return response


def _on_exit(node: LearnerNode) -> None:
    node.stop()
    print(f"learner_node: stopped; checkpoints in {node.run_dir / 'checkpoints'}", file=sys.stderr)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ssrl_ros learner_node``."""
    return run_node(LearnerNode, "learner_node", args, on_exit=_on_exit)

if __name__ == "__main__":
    sys.exit(main())
