"""sim_node and recorder_node as separate processes built by colcon, driven over loopback."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import ChangeState
from rclpy.node import Node
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64MultiArray

from ssrl_core.bag import iter_transitions
from ssrl_core.sim import Simulator
from ssrl_core.tasks import sample_sequence
from ssrl_ros.messages import transition_from_msg, vector_msg
from ssrl_ros.qos import LATCHED, STREAM
from ssrl_ros.runtime import call_service as call
from ssrl_ros.runtime import spin_until
from tests.rosutil import RecorderWatch, start_node, stop

pytestmark = pytest.mark.ros

EPISODE_STEPS = 40
SEED = 3





def _switch(client: Node, srv, index: int = 0, label: str = "") -> bool:
    req = ChangeState.Request()
    req.transition.id = index
    req.transition.label = label
    return call(client, srv, req).success


def test_lockstep_switch_record_and_read_back(colcon_install, ros_env, client, tmp_path):
    bag = tmp_path / "run.mcap"
    sim = start_node(colcon_install, ros_env, "sim_node", "family:=cheetah-vel", f"max_episode_steps:={EPISODE_STEPS}",
                 f"seed:={SEED}")
    rec = start_node(colcon_install, ros_env, "recorder_node", f"output:={bag}")
    try:
        transitions, active = [], []
        client.create_subscription(Float64MultiArray, "transition", lambda m: transitions.append(transition_from_msg(m)), STREAM)
        client.create_subscription(State, "active_task", lambda m: active.append((m.id, m.label)), LATCHED)
        pub = client.create_publisher(Float64MultiArray, "action", STREAM)
        srv = client.create_client(ChangeState, "switch_task")
        assert srv.wait_for_service(timeout_sec=60.0), "sim_node did not offer /switch_task"
        spin_until(client, lambda: client.count_subscribers("/transition") >= 2 and client.count_subscribers("/action") >= 2,
                   20.0, "the recorder to subscribe")
        spin_until(client, lambda: pub.get_subscription_count() >= 2, 20.0, "action subscribers")
        spin_until(client, lambda: bool(active), 10.0, "the latched /active_task")
        watch = RecorderWatch(client)
        spin_until(client, lambda: watch.count("/task_sequence") == 1, 20.0, "the recorder to receive sim_node's messages")
        assert active[-1] == (0, "cheetah-vel-0")

        rng = np.random.default_rng(0)
        actions: list[np.ndarray] = []

        def drive(n: int) -> None:
            for _ in range(n):
                a = rng.uniform(-1, 1, 6)
                actions.append(a)
                k = len(transitions)
                pub.publish(vector_msg("action", a))
                spin_until(client, lambda: len(transitions) > k, 10.0, "a transition after an action")

        drive(50)  # crosses an episode boundary at step 40
        switch_at = len(actions)
        assert _switch(client, srv, 3)
        spin_until(client, lambda: active[-1] == (3, "cheetah-vel-3"), 10.0, "/active_task to follow the switch")
        assert not _switch(client, srv, 9), "an unknown index must be refused"
        assert not _switch(client, srv, 0, "no-such-task"), "an unknown name must be refused"
        # Malformed actions are rejected and do not step the physics.
        pub.publish(vector_msg("action", np.ones(5)))
        pub.publish(vector_msg("action", np.array([0, 0, np.nan, 0, 0, 0.0])))
        drive(20)
        assert _switch(client, srv, label="cheetah-vel-1")
        switch2_at = len(actions)
        drive(5)
        spin_until(client, lambda: watch.count("/transition") == len(actions), 20.0, "the recorder to write every transition")

        # What was published matches an in-process simulator fed the same actions.
        ref = Simulator(sample_sequence("cheetah-vel", 0), 0, SEED, EPISODE_STEPS)
        expected = []
        for i, a in enumerate(actions):
            if i == switch_at:
                ref.switch(3)
            if i == switch2_at:
                ref.switch("cheetah-vel-1")
            expected.append(ref.step(a).transition)
        assert len(transitions) == len(expected) == 75
        for got, want in zip(transitions, expected):
            assert np.array_equal(got.obs, want.obs) and np.array_equal(got.next_obs, want.next_obs)
            assert (got.reward, got.task, got.episode, got.step, got.truncated) == (
                want.reward, want.task, want.episode, want.step, want.truncated)
        assert transitions[EPISODE_STEPS - 1].truncated and transitions[EPISODE_STEPS].step == 0
        after = transitions[switch_at]
        assert (after.task, after.step) == (3, 0) and after.episode == transitions[switch_at - 1].episode + 1
        assert transitions[switch_at + 1].step == 1, "rejected actions must not step the simulation"
    finally:
        rec_out = stop(rec)
        sim_out = stop(sim)
    assert rec.returncode == 0, rec_out
    assert sim.returncode == 0, sim_out
    assert "rejected action" in sim_out and "/switch_task refused" in sim_out

    # Independent reader: rosbags decodes the same transitions and actions.
    with AnyReader([bag]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns["/transition"].msgtype == "std_msgs/msg/Float64MultiArray"
        rows = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=[conns["/transition"]])]
        recorded_actions = [reader.deserialize(raw, c.msgtype).data for c, _, raw in
                            reader.messages(connections=[conns["/action"]])]
        states = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=[conns["/joint_states"]])]
    assert len(rows) == len(transitions)
    for row, t in zip(rows, transitions):
        assert [d.label for d in row.layout.dim][:4] == ["obs", "action", "reward", "next_obs"]
        assert np.array_equal(row.data[:17], t.obs) and row.data[23] == t.reward
    assert len(recorded_actions) == len(actions) + 2  # the two rejected ones are recorded as sent
    assert "bthigh" in states[0].name and len(states[0].position) == len(states[0].name)
    # The project's reader gives the same transitions, and the recorder stored the sequence.
    read = list(iter_transitions(bag))
    assert all(np.array_equal(a.next_obs, b.next_obs) for a, b in zip(read, transitions)) and len(read) == len(transitions)
    # The recording, with its two switches, becomes a dataset folder the learner reads.
    from ssrl_core.bag import load_task_folder
    from ssrl_core.dataset import build_dataset

    report = build_dataset([bag], tmp_path / "data", min_transitions=5, renumber=True)
    assert [t["recorded_as"] for t in report["tasks"].values()] == ["cheetah-vel-0", "cheetah-vel-3", "cheetah-vel-1"]
    assert [t["transitions"] for t in report["tasks"].values()] == [50, 20, 5]
    seq, data = load_task_folder(tmp_path / "data")
    assert [len(d) for d in data] == [50, 20, 5] and seq[1].params == sample_sequence("cheetah-vel", 0)[3].params


def test_follower_sim_tracks_active_task(colcon_install, ros_env, client):
    """With serve_switch_task:=false, sim_node switches when another node publishes /active_task."""
    sim = start_node(colcon_install, ros_env, "sim_node", "serve_switch_task:=false", "family:=ant-dir")
    try:
        transitions = []
        client.create_subscription(Float64MultiArray, "transition", lambda m: transitions.append(transition_from_msg(m)), STREAM)
        announce = client.create_publisher(State, "active_task", LATCHED)
        pub = client.create_publisher(Float64MultiArray, "action", STREAM)
        spin_until(client, lambda: pub.get_subscription_count() >= 1 and announce.get_subscription_count() >= 1, 20.0,
                   "sim_node to subscribe")
        assert not client.create_client(ChangeState, "switch_task").wait_for_service(timeout_sec=1.0), \
            "a following sim_node must not serve /switch_task"
        announce.publish(State(id=2, label="ant-dir-2"))
        seen = []
        def first_task() -> bool:
            pub.publish(vector_msg("action", np.zeros(8)))
            rclpy.spin_once(client, timeout_sec=0.2)
            seen.extend(t.task for t in transitions[len(seen):])
            return 2 in seen
        spin_until(client, first_task, 20.0, "a transition of task 2")
    finally:
        out = stop(sim)
    assert sim.returncode == 0, out
    assert "switched to ant-dir-2" in out


def test_a_second_switch_task_server_is_reported(colcon_install, ros_env, client):
    """Two sim_nodes that both serve /switch_task: each warns, naming the other."""
    from rcl_interfaces.msg import Log
    from rclpy.qos import QoSProfile

    warnings: list[str] = []
    client.create_subscription(Log, "/rosout", lambda m: warnings.append(m.msg) if m.level >= Log.WARN else None,
                               QoSProfile(depth=100))
    first = start_node(colcon_install, ros_env, "sim_node", "family:=cheetah-vel")
    second = start_node(colcon_install, ros_env, "sim_node", "family:=cheetah-vel", node_name="sim_node_b")
    try:
        def both_warned() -> bool:
            return (any("also serves /switch_task (/sim_node_b)" in w for w in warnings)
                    and any("also serves /switch_task (/sim_node)" in w for w in warnings))

        spin_until(client, both_warned, 60.0, "both servers to warn")
    finally:
        outs = [stop(first), stop(second)]
    assert first.returncode == 0 and second.returncode == 0, outs


def test_bad_files_end_a_node_with_one_line(colcon_install, ros_env, tmp_path):
    """A missing or malformed sequence file (sim_node) and a damaged bag (learner_node): status 2, one line naming it."""
    from tests.learner.synthetic import write_task_folder
    from tests.rosutil import wait_exit

    (tmp_path / "list.json").write_text("[1, 2]")
    bags = write_task_folder(tmp_path / "bags", n_tasks=2, episodes=2, length=20)
    data = (bags / "task-1.mcap").read_bytes()
    (bags / "task-1.mcap").write_bytes(data[: len(data) // 2])
    cases = [("sim_node", (f"sequence_file:={tmp_path / 'missing.json'}",), "missing.json: cannot read the task sequence file"),
             ("sim_node", (f"sequence_file:={tmp_path / 'list.json'}",), "list.json: not a task sequence"),
             ("learner_node", (f"bags:={bags}", "scale:=smoke", f"run_dir:={tmp_path / 'run'}"), "task-1.mcap: truncated file")]
    for name, params, words in cases:
        proc = start_node(colcon_install, ros_env, name, *params)
        out = wait_exit(proc)
        assert proc.returncode == 2 and words in out and "Traceback" not in out, out
        assert sum(1 for line in out.splitlines() if "error" in line.lower()) == 1, out
