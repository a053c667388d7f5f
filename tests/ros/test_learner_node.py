"""learner_node as a separate process: progress, checkpoints, serving while training, Ctrl-C."""

from __future__ import annotations

import json
import signal
import subprocess

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String
from std_srvs.srv import Trigger

from ssrl_core.checkpoint import load_checkpoint
from ssrl_core.policy import MultiHeadPolicy
from ssrl_ros.qos import LATCHED, SENSOR
from ssrl_ros.runtime import call_service as call
from ssrl_ros.runtime import spin_until
from tests.learner.synthetic import write_task_folder
from tests.rosutil import start_node, stop

pytestmark = pytest.mark.ros



def _learner(install, env, bags, run_dir, steps: int, *params: str) -> subprocess.Popen:
    return start_node(install, env, "learner_node", f"bags:={bags}", "scale:=smoke", f"steps:={steps}", f"run_dir:={run_dir}",
                      "method:=ss-rl-no-mbts", *params)


def test_learner_reports_checkpoints_and_serves_while_training(colcon_install, ros_env, client, tmp_path):
    bags = write_task_folder(tmp_path / "bags")
    # Training waits for ~/start: /diagnostics is best effort and volatile, so an event published
    # before this client's subscription is matched (discovery is slow under load) never arrives.
    proc = _learner(colcon_install, ros_env, bags, tmp_path / "run", 600, "autostart:=false")
    try:
        checkpoints, kinds = [], []
        client.create_subscription(String, "/learner/checkpoint", lambda m: checkpoints.append(m.data), LATCHED)
        client.create_subscription(DiagnosticArray, "/diagnostics",
                                   lambda m: kinds.extend(s.name for s in m.status), SENSOR)
        status = client.create_client(Trigger, "/learner_node/status")
        start = client.create_client(Trigger, "/learner_node/start")
        assert status.wait_for_service(timeout_sec=60.0) and start.wait_for_service(timeout_sec=60.0)
        spin_until(client, lambda: client.count_publishers("/diagnostics") >= 1, 60.0, "the /diagnostics publisher")
        assert not json.loads(call(client, status, Trigger.Request(), timeout=10.0).message)["running"], \
            "autostart:=false waits for ~/start"
        assert call(client, start, Trigger.Request(), timeout=10.0).success
        spin_until(client, lambda: any("phase_start" in k for k in kinds), 60.0, "a phase to start")
        reply = json.loads(call(client, status, Trigger.Request(), timeout=10.0).message)
        assert reply["running"] and not reply["done"], "the node answers while it trains"
        assert not call(client, start, Trigger.Request(), timeout=10.0).success, "a second ~/start is refused"
        spin_until(client, lambda: len(set(checkpoints)) >= 2 or (checkpoints and checkpoints[-1].endswith("task1-phase3.pt")),
                   120.0, "the checkpoint of the last task")
        spin_until(client, lambda: json.loads(call(client, status, Trigger.Request()).message)["done"], 60.0, "the run to finish")
    finally:
        out = stop(proc)
    assert proc.returncode == 0, out
    assert checkpoints[-1].endswith("task1-phase3.pt")
    assert any("evaluation" in k for k in kinds) and any("checkpoint" in k for k in kinds)
    ck = load_checkpoint(checkpoints[-1])
    assert MultiHeadPolicy.from_checkpoint_state(ck["policy"]).tasks == [0, 1]
    assert (tmp_path / "run" / "results.json").exists()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_cleanly_and_keeps_last_checkpoint(colcon_install, ros_env, client, tmp_path, sig):
    bags = write_task_folder(tmp_path / "bags")
    proc = _learner(colcon_install, ros_env, bags, tmp_path / "run", 4000)
    try:
        checkpoints = []
        client.create_subscription(String, "/learner/checkpoint", lambda m: checkpoints.append(m.data), LATCHED)
        spin_until(client, lambda: bool(checkpoints), 120.0, "the first task's checkpoint")
    finally:
        out = stop(proc, timeout=30.0, sig=sig)
    assert proc.returncode == 0 and "Traceback" not in out, out
    latest = load_checkpoint(tmp_path / "run" / "checkpoints" / "latest.pt")
    assert latest["progress"]["task"] >= 0 and latest["progress"]["phase"] in (1, 2, 3)
    assert not list((tmp_path / "run" / "checkpoints").glob("*.part")), "no half-written checkpoint is left"
    assert not (tmp_path / "run" / "results.json").exists(), "the stopped run did not pretend to finish"
