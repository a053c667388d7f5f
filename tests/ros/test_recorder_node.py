"""recorder_node under faults: a full disk, an existing output, two recorders of one file."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64MultiArray

from ssrl_core.bag import iter_transitions, read_info
from ssrl_ros.messages import vector_msg
from ssrl_ros.qos import STREAM
from ssrl_ros.runtime import spin_until
from tests.rosutil import RecorderWatch, start_node, stop, wait_exit

pytestmark = pytest.mark.ros


def test_a_full_disk_ends_the_recording_with_a_readable_file(colcon_install, ros_env, client, tmp_path):
    bag = tmp_path / "full.mcap"
    env = {**ros_env, "ROS_LOG_DIR": str(tmp_path / "log")}
    sim = start_node(colcon_install, ros_env, "sim_node", "family:=cheetah-vel", "max_episode_steps:=100")
    rec = start_node(colcon_install, env, "recorder_node", f"output:={bag}", "topics:=['transition']",
                     "flush_period:=0.2", file_size_limit=150_000)
    try:
        transitions = []
        client.create_subscription(Float64MultiArray, "transition", lambda m: transitions.append(1), STREAM)
        pub = client.create_publisher(Float64MultiArray, "action", STREAM)
        spin_until(client, lambda: pub.get_subscription_count() >= 1 and client.count_subscribers("/transition") >= 2,
                   30.0, "sim_node and the recorder to subscribe")
        watch = RecorderWatch(client)
        rng = np.random.default_rng(0)

        def step_until_recorder_exits() -> bool:
            if rec.poll() is not None:
                return True
            k = len(transitions)
            pub.publish(vector_msg("action", rng.uniform(-1, 1, 6)))
            # The recorder may end meanwhile, and on a loaded machine DDS may hold a step while it drops the
            # gone reader: an action that brings no transition within 5 s is followed by another, and only
            # the whole wait below has a deadline.
            try:
                spin_until(client, lambda: len(transitions) > k or rec.poll() is not None, 5.0, "a transition")
            except TimeoutError:
                assert sim.poll() is None, f"sim_node exited: {stop(sim)}"
            return rec.poll() is not None

        spin_until(client, step_until_recorder_exits, 240.0, "the recorder to hit the file size limit")
        out = stop(rec)
    finally:
        stop(rec)
        stop(sim)
    assert rec.returncode == 1, out
    assert "failed: File too large" in out and "Traceback" not in out, out
    kept = list(iter_transitions(bag))
    assert 0 < len(kept) <= watch.count("/transition") and len(kept) < len(transitions)
    assert read_info(bag).summary["n_transitions"] == str(len(kept))
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == len(kept)
    assert not list(tmp_path.glob("*.part")) and not list(tmp_path.glob("*.lock"))


def test_an_existing_recording_is_kept_and_a_second_recorder_refused(colcon_install, ros_env, client, tmp_path):
    bag = tmp_path / "run.mcap"
    bag.write_bytes(b"an earlier recording")
    first = start_node(colcon_install, ros_env, "recorder_node", f"output:={bag}")
    out = wait_exit(first)
    assert first.returncode == 2 and "already exists" in out and "Traceback" not in out, out
    assert bag.read_bytes() == b"an earlier recording"

    other = tmp_path / "other.mcap"
    a = start_node(colcon_install, ros_env, "recorder_node", f"output:={other}")
    try:
        watch = RecorderWatch(client)
        spin_until(client, lambda: watch.counts != {} or client.count_subscribers("/transition") >= 1, 30.0,
                   "the first recorder to start")
        b = start_node(colcon_install, ros_env, "recorder_node", f"output:={other}")
        out_b = wait_exit(b)
    finally:
        out_a = stop(a)
    assert b.returncode == 2 and "another writer is recording" in out_b, out_b
    assert a.returncode == 0, out_a
    assert read_info(other).summary["n_transitions"] == "0"

    blocked = tmp_path / "a-file"
    blocked.write_text("not a folder")
    c = start_node(colcon_install, ros_env, "recorder_node", f"output:={blocked / 'x.mcap'}")
    out_c = wait_exit(c)
    assert c.returncode == 2 and "cannot write" in out_c and "Traceback" not in out_c, out_c
