"""The robot's own loop with real nodes in separate processes: drive and record two tasks with a switch,
learn from the recording (learner_node builds the dataset), hot-reload the new heads, serve each one."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import ChangeState
from std_msgs.msg import Float64MultiArray, String

from ssrl_core.bag import read_info
from ssrl_core.checkpoint import load_checkpoint
from ssrl_core.policy import MultiHeadPolicy
from ssrl_ros.messages import transition_from_msg, vector_msg
from ssrl_ros.qos import LATCHED, STREAM
from ssrl_ros.runtime import call_service as call
from ssrl_ros.runtime import spin_until
from tests.rosutil import RecorderWatch, start_node, stop

pytestmark = pytest.mark.ros

STEPS_PER_TASK = 300


def _switch(client, srv, index: int) -> bool:
    req = ChangeState.Request()
    req.transition.id = index
    return call(client, srv, req).success


def test_drive_record_learn_reload_serve(colcon_install, ros_env, client, tmp_path):
    bag = tmp_path / "drive.mcap"
    procs = {"sim": start_node(colcon_install, ros_env, "sim_node", "family:=cheetah-vel", "max_episode_steps:=100"),
             "recorder": start_node(colcon_install, ros_env, "recorder_node", f"output:={bag}")}
    try:
        # 1. A scripted driver drives task 0, switches to task 1, drives it; the recorder records everything.
        transitions = []
        client.create_subscription(Float64MultiArray, "transition", lambda m: transitions.append(transition_from_msg(m)),
                                   STREAM)
        pub = client.create_publisher(Float64MultiArray, "action", STREAM)
        srv = client.create_client(ChangeState, "switch_task")
        assert srv.wait_for_service(timeout_sec=60.0)
        spin_until(client, lambda: pub.get_subscription_count() >= 2 and client.count_subscribers("/transition") >= 2,
                   60.0, "sim_node and the recorder to subscribe")
        watch = RecorderWatch(client)
        spin_until(client, lambda: watch.count("/task_sequence") == 1, 30.0, "the recorder to receive the sequence")
        rng = np.random.default_rng(0)

        def drive(n: int) -> None:
            for _ in range(n):
                k = len(transitions)
                pub.publish(vector_msg("action", rng.uniform(-1, 1, 6)))
                spin_until(client, lambda: len(transitions) > k, 10.0, "a transition after an action")

        drive(STEPS_PER_TASK)
        assert _switch(client, srv, 1)
        drive(STEPS_PER_TASK)
        spin_until(client, lambda: watch.count("/transition") == 2 * STEPS_PER_TASK, 30.0, "the recorder to write all")
        out = stop(procs.pop("recorder"))
        assert "wrote" in out, out
        out = stop(procs.pop("sim"))

        # 2-3. learner_node builds the dataset from the recording and learns it; it announces the checkpoint.
        checkpoints = []
        client.create_subscription(String, "/learner/checkpoint", lambda m: checkpoints.append(m.data), LATCHED)
        procs["learner"] = start_node(colcon_install, ros_env, "learner_node", f"recordings:={bag}", "scale:=smoke",
                                      "steps:=60", "method:=ss-rl-no-mbts", f"run_dir:={tmp_path / 'run'}")
        # 4. policy_node starts without a checkpoint, takes the announced one; sim_node follows its /active_task.
        procs["policy"] = start_node(colcon_install, ros_env, "policy_node")
        spin_until(client, lambda: any(c.endswith("task1-phase3.pt") for c in checkpoints), 240.0,
                   "the learner to finish both tasks")
        loads = []
        client.create_subscription(String, "/policy_node/reload_result", lambda m: loads.append(m.data), LATCHED)
        spin_until(client, lambda: any("task1-phase3.pt" in s and '"success": true' in s for s in loads), 60.0,
                   "policy_node to load the last checkpoint")
        procs["sim"] = start_node(colcon_install, ros_env, "sim_node", "family:=cheetah-vel", "max_episode_steps:=100",
                                  "serve_switch_task:=false")
        # 5. An outside /switch_task client gets actions from each learned head.
        heads = MultiHeadPolicy.from_checkpoint_state(load_checkpoint(checkpoints[-1])["policy"])
        active = []
        client.create_subscription(State, "active_task", lambda m: active.append(m.id), LATCHED)
        switch = client.create_client(ChangeState, "switch_task")
        for task in (1, 0):
            spin_until(client, lambda: switch.wait_for_service(timeout_sec=0.1), 60.0, "policy_node's /switch_task")
            assert _switch(client, switch, task)
            n = len(transitions)
            spin_until(client, lambda: sum(t.task == task for t in transitions[n:]) >= 20, 60.0, f"steps of task {task}")
            steps = [t for t in transitions[n:] if t.task == task][-10:]  # the new policy takes over at the first step
            for t in steps:
                np.testing.assert_allclose(t.action, np.clip(heads.numpy_head(task)(t.obs), -1, 1), atol=1e-9)
    finally:
        outs = {name: stop(p, timeout=30.0) for name, p in procs.items()}
    failed = {name: outs[name][-2000:] for name, p in procs.items() if p.returncode != 0}
    assert not failed, failed
    built = list((tmp_path / "run" / "datasets").glob("*/task-1.mcap"))
    assert len(built) == 1 and read_info(built[0]).dataset["driver"] == "external"
    # The recording says which simulator made it; the dataset carries that on.
    simulators = json.loads(read_info(bag).dataset["simulator"])
    assert [s["parameters"]["family"] for s in simulators] == ["cheetah-vel"]
    assert simulators[0]["parameters"]["max_episode_steps"] == 100 and simulators[0]["node"] == "/sim_node"
    assert simulators[0]["mujoco"] == mujoco.__version__ and simulators[0]["act_dim"] == 6
    provenance = json.loads(read_info(built[0]).dataset["provenance"])
    assert [p["simulator"] for p in provenance] == [simulators]
