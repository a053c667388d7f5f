"""SAC environment steps per second: SBX (JAX, the collector's) against Stable-Baselines3 (PyTorch), side by side.

    .venv/bin/python benchmarks/bench_collector.py [--family cheetah-vel] [--steps 3000]

Same task, same settings (256x256 MLPs, batch 256, one gradient step per environment
step, 500 warm-up steps excluded from the timing), one thread each, run one after the other
in this process's machine state; prints a Markdown table with the ratio.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")


def _rate(make, family: str, steps: int) -> float:
    from ssrl_core.envs import TaskEnv
    from ssrl_core.tasks import sample_sequence

    env = TaskEnv(family, sample_sequence(family, 0, 1)[0], 1000)
    model = make(env)
    model.learn(600)  # warm-up steps and JIT compilation, not timed
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="cheetah-vel")
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    import sbx
    import stable_baselines3
    import torch

    torch.set_num_threads(1)
    rates = {
        f"SBX {sbx.__version__} SAC": _rate(lambda e: sbx.SAC("MlpPolicy", e, seed=0, learning_starts=500, verbose=0),
                                            args.family, args.steps),
        f"Stable-Baselines3 {stable_baselines3.__version__} SAC": _rate(
            lambda e: stable_baselines3.SAC("MlpPolicy", e, seed=0, learning_starts=500, verbose=0, device="cpu"),
            args.family, args.steps),
    }
    base = list(rates.values())[1]
    print(f"| {args.family}, {args.steps} timed steps | env steps/s | ratio to SB3 |\n|---|---:|---:|")
    for name, rate in rates.items():
        print(f"| {name} | {rate:.1f} | {rate / base:.2f} |")


if __name__ == "__main__":
    main()
