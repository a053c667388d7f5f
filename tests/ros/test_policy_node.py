"""policy_node with sim_node and recorder_node as separate processes: switching, reload, evaluation."""

from __future__ import annotations

import json
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
import rclpy
from lifecycle_msgs.srv import ChangeState
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from ssrl_core.bag import iter_transitions, read_info
from ssrl_core.checkpoint import load_checkpoint, save_checkpoint
from ssrl_core.config import LearnConfig
from ssrl_core.continual import ContinualLearner
from ssrl_core.dataset import build_dataset
from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.tasks import sample_sequence
from ssrl_ros.messages import transition_from_msg
from ssrl_ros.qos import LATCHED, LATCHED_QUEUE, STREAM
from ssrl_ros.runtime import call_service as call
from ssrl_ros.runtime import spin_until
from tests.conftest import node_executable
from tests.learner.synthetic import write_task_folder
from tests.rosutil import RecorderWatch, start_node, stop

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """A 2-head smoke checkpoint, a copy with other weights, and a broken file (and walker/walker.pt beside them)."""
    base = tmp_path_factory.mktemp("ckpt")
    bags = write_task_folder(base / "bags")
    ContinualLearner(bags, base / "run", LearnConfig.for_scale("smoke", method="finetune", steps=100), progress=False).run()
    good = base / "run" / "checkpoints" / "latest.pt"
    ck = load_checkpoint(good)
    for key, value in ck["policy"]["weights"].items():
        if key.startswith("heads."):
            ck["policy"]["weights"][key] = value + 0.5
    other = save_checkpoint(base / "other" / "other.pt", {k: v for k, v in ck.items() if k != "format"})
    broken = base / "broken.pt"
    broken.write_bytes(good.read_bytes()[:1000])
    ck["sequence"] = sample_sequence("walker-dir", 0).to_dict()  # same sizes (17/6), another family
    save_checkpoint(base / "walker" / "walker.pt", {k: v for k, v in ck.items() if k != "format"})
    return good, other, broken


def _heads(path: Path) -> MultiHeadPolicy:
    return MultiHeadPolicy.from_checkpoint_state(load_checkpoint(path)["policy"])


def test_switch_reload_and_bad_input_over_ros(colcon_install, ros_env, client, checkpoints, tmp_path):
    good, other, broken = checkpoints
    bag = tmp_path / "loop.mcap"
    procs = {
        "sim": start_node(colcon_install, ros_env, "sim_node", "serve_switch_task:=false", "max_episode_steps:=30", "n_tasks:=2"),
        "recorder": start_node(colcon_install, ros_env, "recorder_node", f"output:={bag}"),
    }
    try:
        transitions = []
        client.create_subscription(Float64MultiArray, "transition", lambda m: transitions.append(transition_from_msg(m)), STREAM)
        notice = client.create_publisher(String, "learner/checkpoint", LATCHED)
        bad_obs = client.create_publisher(Float64MultiArray, "observation", LATCHED)
        switch = client.create_client(ChangeState, "switch_task")
        reload = client.create_client(Trigger, "/policy_node/reload")
        watch = RecorderWatch(client)
        # The loop starts with policy_node, so the recorder is matched first and must then record every step.
        spin_until(client, lambda: watch.count("/task_sequence") == 1 and client.count_subscribers("/transition") >= 2,
                   20.0, "the recorder to match the simulator")
        procs["policy"] = start_node(colcon_install, ros_env, "policy_node", f"checkpoint:={good}")
        assert switch.wait_for_service(timeout_sec=60.0) and reload.wait_for_service(timeout_sec=60.0)
        spin_until(client, lambda: len(transitions) >= 40, 30.0, "the closed loop to run")
        spin_until(client, lambda: watch.count("/action") > 0 and watch.count("/active_task") > 0, 20.0,
                   "the recorder to match policy_node")

        def request(task: int = 0, label: str = "") -> bool:
            req = ChangeState.Request()
            req.transition.id, req.transition.label = task, label
            return call(client, switch, req).success

        assert request(1)
        n_switch = len(transitions)
        spin_until(client, lambda: any(t.task == 1 for t in transitions[n_switch:]) and len(transitions) > n_switch + 40,
                   30.0, "steps of task 1")
        assert not request(7) and not request(label="walker-dir-0")
        n = len(transitions)
        spin_until(client, lambda: len(transitions) > n + 20, 20.0, "the loop to keep running after a refused switch")
        # A malformed observation from elsewhere is skipped, never answered with NaN.
        bad_obs.publish(Float64MultiArray(data=[float("nan")] * 3))
        # A broken checkpoint and another family's (same sizes) are refused; the old policy keeps running.
        results = []
        client.create_subscription(String, "/policy_node/reload_result", lambda m: results.append(json.loads(m.data)), LATCHED)
        notice.publish(String(data=str(broken)))
        spin_until(client, lambda: any(r["path"] == str(broken) for r in results), 30.0, "the outcome of the broken load")
        walker = broken.parent / "walker" / "walker.pt"
        notice.publish(String(data=str(walker)))
        spin_until(client, lambda: any(r["path"] == str(walker) for r in results), 30.0, "the outcome of the walker load")
        assert [r["success"] for r in results] == [False, False] and "it is for walker-dir" in results[1]["message"]
        n = len(transitions)
        spin_until(client, lambda: len(transitions) > n + 30, 20.0, "steps after the refused checkpoints")
        assert request(label="cheetah-vel-1"), "the served sequence still switches"
        n_reload = len(transitions)
        notice.publish(String(data=str(other)))
        spin_until(client, lambda: len(results) == 3, 30.0, "the outcome of the good load")
        assert results[2]["success"] and results[2]["path"] == str(other)
        spin_until(client, lambda: len(transitions) > n_reload + 60, 30.0, "steps after the good reload")
        answer = call(client, reload, Trigger.Request())
        assert answer.success and "in the background" in answer.message and "/policy_node/reload_result" in answer.message
        spin_until(client, lambda: len(results) == 4, 30.0, "the outcome of ~/reload")
        assert results[3] == {"path": str(good), "success": True, "message": results[3]["message"]}
        n_back = len(transitions)
        spin_until(client, lambda: len(transitions) > n_back + 60, 30.0, "steps after ~/reload")
        seen = len(transitions)  # the loop keeps running: wait for the recorder to pass this count, not a moving one
        spin_until(client, lambda: watch.count("/transition") >= seen, 20.0, "the recorder to catch up")
    finally:
        outs = {name: stop(p) for name, p in procs.items()}
    failed = {name: (p.returncode, outs[name][-3000:]) for name, p in procs.items() if p.returncode != 0}
    assert not failed, failed
    assert "/switch_task refused" in outs["policy"] and "refused checkpoint" in outs["policy"]
    assert "skipped observation" in outs["policy"]

    # Every recorded step's action is the output of the head of its task: old weights, new, old again.
    old, new = _heads(good), _heads(other)
    recorded = list(iter_transitions(bag))
    missing = {(t.episode, t.step) for t in transitions} - {(t.episode, t.step) for t in recorded}
    assert not missing, f"{len(missing)} of the {len(transitions)} steps seen are not in the recording"
    which = []
    for t in recorded:
        a_old = np.clip(old.numpy_head(t.task)(t.obs), -1, 1)
        a_new = np.clip(new.numpy_head(t.task)(t.obs), -1, 1)
        if np.array_equal(t.action, a_old):
            which.append("old")
        elif np.array_equal(t.action, a_new):
            which.append("new")
        else:
            raise AssertionError(f"action of step {t.step} (task {t.task}) is neither head's output")
    first_new = which.index("new")
    last_new = len(which) - 1 - which[::-1].index("new")
    assert set(which[first_new:last_new + 1]) == {"new"}, "after the swap only the new policy acts"
    assert set(which[last_new + 1:]) == {"old"} and len(which) - last_new > 60, "~/reload brought the first weights back"
    tasks = [t.task for t in recorded]
    k = tasks.index(1)
    assert set(tasks[:k]) == {0} and set(tasks[k:]) == {1}, "one switch, between two steps"
    # A new episode starts at the switch; when the switch lands just after an episode ended, the episode the
    # simulator had begun takes no step and is replaced, so the id may move on by two.
    assert recorded[k].step == 0 and recorded[k].episode in (recorded[k - 1].episode + 1, recorded[k - 1].episode + 2)
    with AnyReader([bag]) as reader:
        assert {c.topic for c in reader.connections} >= {"/transition", "/action", "/active_task", "/serving_checkpoint"}
        assert sum(1 for _ in reader.messages()) > len(recorded)
    # The recording names who drove: the two checkpoints that acted, by path and SHA-256; a dataset keeps it.
    import hashlib

    drivers = json.loads(read_info(bag).dataset["driver"])
    assert [d["path"] for d in drivers] == [str(good.resolve()), str(other.resolve())]
    assert drivers[1]["sha256"] == hashlib.sha256(other.read_bytes()).hexdigest()
    build_dataset([bag], tmp_path / "data", min_transitions=5)
    assert json.loads(read_info(tmp_path / "data" / "task-1.mcap").dataset["driver"]) == drivers


def test_closed_loop_evaluation_equals_offline(colcon_install, ros_env, checkpoints, tmp_path):
    good, _, _ = checkpoints
    bag = tmp_path / "eval.mcap"
    out = subprocess.run([str(node_executable(colcon_install, "evaluate")), "--checkpoint", str(good), "--episodes", "2",
                          "--compare-offline", "--record", str(bag), "--json"],
                         env=ros_env, capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout + out.stderr
    results = json.loads(out.stdout[out.stdout.index("{"):])
    assert sorted(results) == ["cheetah-vel-0", "cheetah-vel-1"], "heads keyed by task name, as ssrl evaluate"
    for row in results.values():
        np.testing.assert_allclose(row["returns"], row["offline_returns"], rtol=1e-9)
    table = subprocess.run([str(node_executable(colcon_install, "evaluate")), "--checkpoint", str(good), "--episodes", "1",
                            "--compare-offline"], env=ros_env, capture_output=True, text=True, timeout=240)
    assert table.returncode == 0 and "| cheetah-vel-1 | 1 |" in table.stdout and "| yes |" in table.stdout
    with AnyReader([bag]) as reader:
        n = sum(1 for c, _, _ in reader.messages() if c.topic == "/transition")
    assert n >= 2 * 2 * 50
    assert sum(1 for _ in iter_transitions(bag)) == n


def _fuzz_messages(rng: np.random.Generator, fields: list[tuple[str, int]], n: int) -> list[Float64MultiArray]:
    """Messages of random layouts, lengths and values around a valid record of ``fields``."""
    from std_msgs.msg import MultiArrayDimension

    specials = [float("nan"), float("inf"), -float("inf"), -1.0, 0.5, 1e300, 2.0**60, 0.0, 3.0]
    out = []
    for _ in range(n):
        dims, data = [], []
        for label, size in fields:
            kind = rng.integers(5)
            if kind == 0:
                size = 0  # an empty field
            elif kind == 1:
                size = int(rng.integers(0, 40))  # a wrong length
            values = list(rng.normal(size=size) * 10 ** rng.integers(0, 6))
            if size and rng.random() < 0.6:
                values[int(rng.integers(size))] = float(rng.choice(specials))
            dims.append(MultiArrayDimension(label=label if rng.random() > 0.1 else "junk", size=size, stride=size))
            data += values
        msg = Float64MultiArray()
        msg.layout.dim = dims if rng.random() > 0.05 else []
        if rng.random() < 0.1:
            data = data[: int(rng.integers(0, len(data) + 1))]  # a layout that does not add up
        msg.data = [float(x) for x in data]
        out.append(msg)
    return out


def test_nodes_survive_fuzzed_observations_and_actions(colcon_install, ros_env, client, checkpoints):
    """Random layouts, lengths and values (NaN, inf, empty, fractional counters) never stop either node."""
    good, _, _ = checkpoints
    procs = {"sim": start_node(colcon_install, ros_env, "sim_node", "serve_switch_task:=false", "max_episode_steps:=30",
                               "n_tasks:=2")}
    try:
        transitions = []
        client.create_subscription(Float64MultiArray, "transition", lambda m: transitions.append(m), STREAM)
        bad_obs = client.create_publisher(Float64MultiArray, "observation", LATCHED_QUEUE)
        bad_act = client.create_publisher(Float64MultiArray, "action", STREAM)
        procs["policy"] = start_node(colcon_install, ros_env, "policy_node", f"checkpoint:={good}")
        spin_until(client, lambda: len(transitions) >= 20, 60.0, "the closed loop to run")
        spin_until(client, lambda: client.count_subscribers("/observation") >= 1 and client.count_subscribers("/action") >= 1,
                   20.0, "both nodes to subscribe")
        rng = np.random.default_rng(0)
        obs_msgs = _fuzz_messages(rng, [("obs", 17), ("task", 1), ("episode", 1), ("step", 1)], 300)
        act_msgs = _fuzz_messages(rng, [("action", 6), ("episode", 1), ("step", 1)], 300)
        for k, (o, a) in enumerate(zip(obs_msgs, act_msgs)):
            bad_obs.publish(o)
            bad_act.publish(a)
            if k % 10 == 9:  # let the queues drain now and then (observation history 10 on the subscriber)
                rclpy.spin_once(client, timeout_sec=0.05)
        n = len(transitions)
        spin_until(client, lambda: len(transitions) > n + 60, 40.0, "the loop to keep running after the fuzzing")
        assert all(p.poll() is None for p in procs.values()), "a node died"
    finally:
        outs = {name: stop(p) for name, p in procs.items()}
    failed = {name: (p.returncode, outs[name][-3000:]) for name, p in procs.items() if p.returncode != 0}
    assert not failed, failed
    assert "skipped observation" in outs["policy"] and "rejected action" in outs["sim"]
    assert "Traceback" not in outs["policy"] + outs["sim"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_a_running_loop_cleanly_every_time(colcon_install, ros_env, client, checkpoints, sig):
    """SIGTERM (systemd, docker, launch) and SIGINT end sim_node and policy_node mid-loop with status 0, 4 times in a row.

    Each attempt's nodes have names of their own, and the loop is counted only once both are on the graph: the
    client may still hold the previous attempt's transitions, which would otherwise count as this loop running
    and send the signal to a node still starting up."""
    good, _, _ = checkpoints
    transitions = []
    client.create_subscription(Float64MultiArray, "transition", lambda m: transitions.append(1), STREAM)
    for attempt in range(4):
        names = {f"sim_node_{attempt}", f"policy_node_{attempt}"}
        sim = start_node(colcon_install, ros_env, "sim_node", "max_episode_steps:=30", "n_tasks:=2",
                         node_name=f"sim_node_{attempt}")
        policy = start_node(colcon_install, ros_env, "policy_node", f"checkpoint:={good}", node_name=f"policy_node_{attempt}")
        try:
            spin_until(client, lambda: names <= set(client.get_node_names()), 60.0, "both nodes to be on the graph")
            k = len(transitions)
            spin_until(client, lambda: len(transitions) > k + 20, 60.0, "the closed loop to run")
        finally:
            outs = {"policy": stop(policy, sig=sig), "sim": stop(sim, sig=sig)}
        for name, proc in (("policy", policy), ("sim", sim)):
            assert proc.returncode == 0, f"attempt {attempt}, {name}: {outs[name]}"
            assert "Traceback" not in outs[name] and "RCLError" not in outs[name], outs[name]
