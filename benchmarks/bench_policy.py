"""policy_node benchmark: observation→action latency over ROS 2 vs in-process, and closed-loop steps/s.

    .venv/bin/python benchmarks/bench_policy.py --checkpoint runs/<run>/checkpoints/latest.pt [--n 2000]

Latency: a driver node publishes an observation record and waits for policy_node's
action (loopback, reliable QoS), N times; the same observations go through the same
NumPy head in-process. Closed loop: the ROS evaluator (sim_node lockstep + policy_node)
next to the in-process evaluator on the same episodes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", "78")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from ssrl_core.checkpoint import load_checkpoint  # noqa: E402
from ssrl_core.machine import cpu_model  # noqa: E402
from ssrl_core.policy import MultiHeadPolicy  # noqa: E402

BIN = Path(sys.executable).parent


def _pct(xs: list[float]) -> tuple[float, float]:
    return float(np.percentile(xs, 50)), float(np.percentile(xs, 99))


def latency(checkpoint: str, n: int) -> tuple[tuple[float, float], tuple[float, float]]:
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from ssrl_ros.messages import record_msg
    from ssrl_ros.qos import LATCHED, STREAM
    from ssrl_ros.runtime import spin_until

    policy = MultiHeadPolicy.from_checkpoint_state(load_checkpoint(checkpoint)["policy"])
    head = policy.tasks[0]
    obs = np.random.default_rng(0).normal(size=(n, policy.obs_dim))
    act = policy.numpy_head(head)
    local = []
    for o in obs:
        t = time.perf_counter()
        act(o)
        local.append((time.perf_counter() - t) * 1e3)
    proc = subprocess.Popen([str(BIN / "policy_node"), "--ros-args", "-p", f"checkpoint:={checkpoint}", "-p", "follow_learner:=false"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = Node("latency_driver")
    got = [0]
    node.create_subscription(Float64MultiArray, "action", lambda _m: got.__setitem__(0, got[0] + 1), STREAM)
    pub = node.create_publisher(Float64MultiArray, "observation", LATCHED)
    spin_until(node, lambda: pub.get_subscription_count() >= 1 and node.count_publishers("/action") >= 1, 30.0, "policy_node")
    remote = []
    for i, o in enumerate(obs):
        k = got[0]
        msg = record_msg([("obs", o), ("task", np.array([head])), ("episode", np.array([0])), ("step", np.array([i]))])
        t = time.perf_counter()
        pub.publish(msg)
        while got[0] == k:
            rclpy.spin_once(node, timeout_sec=1.0)
        remote.append((time.perf_counter() - t) * 1e3)
    node.destroy_node()
    rclpy.shutdown()
    proc.terminate()
    proc.wait(timeout=20)
    return _pct(remote[50:]), _pct(local[50:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--horizon", type=int, default=1000)
    args = parser.parse_args()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}; checkpoint {args.checkpoint}\n")
    (r50, r99), (l50, l99) = latency(args.checkpoint, args.n)
    print(f"| observation → action, {args.n} round trips | p50 (ms) | p99 (ms) |\n|---|---:|---:|")
    print(f"| through policy_node over ROS 2 (loopback) | {r50:.3f} | {r99:.3f} |")
    print(f"| same head in-process (NumPy) | {l50:.3f} | {l99:.3f} |")
    out = subprocess.run([str(BIN / "evaluate"), "--checkpoint", args.checkpoint, "--episodes", str(args.episodes),
                          "--max-episode-steps", str(args.horizon), "--compare-offline"], capture_output=True, text=True, timeout=3000)
    res = json.loads(out.stdout[out.stdout.index("{"):])
    steps = args.episodes * args.horizon * len(res)
    ros_s = sum(r["ros_s"] for r in res.values())
    off_s = sum(r["offline_s"] for r in res.values())
    same = all(np.allclose(r["ros_returns"], r["offline_returns"], rtol=1e-9) for r in res.values())
    print(f"\n| closed loop, {len(res)} heads × {args.episodes} episode(s) × {args.horizon} steps | steps/s | ratio |\n|---|---:|---:|")
    print(f"| sim_node lockstep + policy_node over ROS 2 | {steps / ros_s:,.0f} | {off_s / ros_s:.3f} |")
    print(f"| in-process evaluator | {steps / off_s:,.0f} | 1.000 |")
    print(f"\nreturns equal between the two: {same}")


if __name__ == "__main__":
    main()
