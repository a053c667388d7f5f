"""Foundation benchmark: sim_node over ROS vs a bare env loop; recorder vs plain MCAP writers.

    .venv/bin/python benchmarks/bench_foundation.py [--steps 3000] [--messages 20000]

Runs everything side by side in one process run and prints a Markdown table with ratios.
ROS traffic stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
"""

from __future__ import annotations

import argparse
import io
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", "77")

import numpy as np  # noqa: E402

from ssrl_core.bag import TRANSITION_TOPIC, TRANSITION_TYPE, BagWriter, encode_float64_multiarray, iter_transitions  # noqa: E402
from ssrl_core.data import Transition, layout_sizes, pack_transition  # noqa: E402
from ssrl_core.envs import TaskEnv  # noqa: E402
from ssrl_core.machine import cpu_model  # noqa: E402
from ssrl_core.msgdefs import msgdef  # noqa: E402

BIN = Path(sys.executable).parent
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def bare_env(family: str, steps: int) -> float:
    env = TaskEnv(family)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, env.action_space.shape[0]))
    t = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def ros_lockstep(family: str, steps: int, record_to: Path | None) -> tuple[float, int]:
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from ssrl_ros.messages import vector_msg
    from ssrl_ros.qos import STREAM

    procs = [subprocess.Popen([str(BIN / "sim_node"), "--ros-args", "-p", f"family:={family}", "-p", "publish_joint_states:=false"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    if record_to is not None:
        procs.append(subprocess.Popen([str(BIN / "recorder_node"), "--ros-args", "-p", f"output:={record_to}",
                                       "-p", "topics:=[transition,task_sequence]"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    rclpy.init()
    node = Node("bench_driver")
    got = [0]
    node.create_subscription(Float64MultiArray, "transition", lambda _m: got.__setitem__(0, got[0] + 1), STREAM)
    pub = node.create_publisher(Float64MultiArray, "action", STREAM)
    from ssrl_ros.runtime import spin_until
    from tests.rosutil import RecorderWatch

    watch = RecorderWatch(node)
    spin_until(node, lambda: pub.get_subscription_count() >= 1, 30.0, "sim_node")
    if record_to is not None:
        spin_until(node, lambda: watch.count("/task_sequence") == 1, 30.0, "recorder_node to match sim_node")
    act_dim = TaskEnv(family).action_space.shape[0]
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, act_dim))
    t = time.perf_counter()
    for a in actions:
        k = got[0]
        pub.publish(vector_msg("action", a))
        while got[0] == k:
            rclpy.spin_once(node, timeout_sec=1.0)
    rate = steps / (time.perf_counter() - t)
    if record_to is not None:
        spin_until(node, lambda: watch.count("/transition") == steps, 30.0, "recorder_node to write every transition")
    node.destroy_node()
    rclpy.shutdown()
    for p in procs:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=20)
    recorded = sum(1 for _ in iter_transitions(record_to)) if record_to is not None else 0
    return rate, recorded


def writers(n: int) -> dict[str, float]:
    from mcap.writer import CompressionType, Writer
    from mcap_ros2.writer import Writer as Ros2Writer

    rng = np.random.default_rng(0)
    items = [Transition(rng.normal(size=17), rng.uniform(-1, 1, 6), float(rng.normal()), rng.normal(size=17), False, False, 0, 0, i)
             for i in range(n)]
    layout = layout_sizes(17, 6)
    cdr = [encode_float64_multiarray(layout, pack_transition(t)) for t in items]
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        w = BagWriter(Path(tmp) / "r.mcap", {})
        for i, raw in enumerate(cdr):  # what recorder_node does per received message
            w.write_raw(TRANSITION_TOPIC, TRANSITION_TYPE, raw, i)
        w.close()
        out["recorder write path (BagWriter.write_raw, CDR from the middleware)"] = n / (time.perf_counter() - t)
        t = time.perf_counter()
        w = BagWriter(Path(tmp) / "c.mcap", {})
        for i, tr in enumerate(items):  # what the collector does
            w.write_transition(tr, i)
        w.close()
        out["collector write path (BagWriter.write_transition, encode + write)"] = n / (time.perf_counter() - t)
    buf = io.BytesIO()
    t = time.perf_counter()
    w2 = Writer(buf, compression=CompressionType.ZSTD)
    w2.start(profile="ros2", library="bench")
    sid = w2.register_schema(TRANSITION_TYPE, "ros2msg", msgdef(TRANSITION_TYPE).encode())
    cid = w2.register_channel(TRANSITION_TOPIC, "cdr", sid)
    for i, raw in enumerate(cdr):
        w2.add_message(cid, i, raw, i, i)
    w2.finish()
    out["plain mcap Writer.add_message (same CDR bytes)"] = n / (time.perf_counter() - t)
    buf = io.BytesIO()
    t = time.perf_counter()
    w3 = Ros2Writer(buf)
    schema = w3.register_msgdef(TRANSITION_TYPE, msgdef(TRANSITION_TYPE))
    dims = [{"label": label, "size": s, "stride": s} for label, s in layout]
    for i, tr in enumerate(items):
        w3.write_message(TRANSITION_TOPIC, schema, {"layout": {"dim": dims, "data_offset": 0}, "data": pack_transition(tr).tolist()}, i, i, i)
    w3.finish()
    out["plain mcap_ros2 Writer.write_message (dict encode + write)"] = n / (time.perf_counter() - t)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="cheetah-vel")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--messages", type=int, default=20000)
    args = parser.parse_args()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    bare = bare_env(args.family, args.steps)
    ros, _ = ros_lockstep(args.family, args.steps, None)
    with tempfile.TemporaryDirectory() as tmp:
        ros_rec, recorded = ros_lockstep(args.family, args.steps, Path(tmp) / "run.mcap")
    print(f"\n| {args.family}, {args.steps} steps | steps/s | ratio to bare env |\n|---|---:|---:|")
    print(f"| bare TaskEnv.step loop | {bare:,.0f} | 1.00 |")
    print(f"| sim_node lockstep over ROS 2 (driver in another process) | {ros:,.0f} | {ros / bare:.3f} |")
    print(f"| same, with recorder_node recording /transition ({recorded} of {args.steps} recorded) | {ros_rec:,.0f} | {ros_rec / bare:.3f} |")
    rates = writers(args.messages)
    base = rates["plain mcap Writer.add_message (same CDR bytes)"]
    print(f"\n| writer, {args.messages} transition messages, zstd | messages/s | ratio to plain mcap |\n|---|---:|---:|")
    for name, rate in rates.items():
        print(f"| {name} | {rate:,.0f} | {rate / base:.2f} |")


if __name__ == "__main__":
    main()
