"""Online learners for the collector, side by side on one task: evaluation curve and env steps/s.

    .venv/bin/python benchmarks/bench_online_learners.py [--family ant-dir] [--task 0] [--steps 60000]
        [--algorithms sac,crossq] [--eval-interval 10000]

Each learner runs as the collector builds it (``ssrl_core.collect.online_learner`` with
``ONLINE_KWARGS``: SAC 256×256, CrossQ with 256×256 critics; seed = the collector's for
that task, the first 1,000 steps uniform random), one thread, one after the other. Every
``--eval-interval`` steps the deterministic policy is evaluated over 5 episodes with the
collector's evaluation seeds. Prints one Markdown table: the return of each learner at
each evaluation step, the zero-action and uniform-random returns, and the steps/s.
This is what chose CrossQ for ant-dir at bench scale (README, *Datasets*).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import numpy as np


def _curve(algorithm: str, family: str, task_index: int, steps: int, interval: int) -> tuple[dict[int, float], float]:
    from stable_baselines3.common.callbacks import BaseCallback

    from ssrl_core.collect import ONLINE_KWARGS, online_learner
    from ssrl_core.envs import TaskEnv
    from ssrl_core.evaluate import episode_returns
    from ssrl_core.tasks import sample_sequence

    task = sample_sequence(family, 0).tasks[task_index]
    seed = task.index  # the collector's seed for collector seed 0
    env = TaskEnv(family, task)
    curve: dict[int, float] = {}
    eval_time = [0.0]

    class _Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % interval == 0:
                t = time.perf_counter()
                policy = self.model.policy
                curve[self.num_timesteps] = float(np.mean(episode_returns(
                    lambda o: policy.predict(o, deterministic=True)[0], task, 5, seed + 20_000)))
                eval_time[0] += time.perf_counter() - t
                print(f"{algorithm} {self.num_timesteps} {curve[self.num_timesteps]:.1f}", flush=True)
            return True

    model = online_learner(algorithm)("MlpPolicy", env, seed=seed, learning_starts=1_000, buffer_size=steps, verbose=0,
                                      **ONLINE_KWARGS[algorithm])
    start = time.perf_counter()
    model.learn(steps, callback=_Evaluate())
    return curve, steps / (time.perf_counter() - start - eval_time[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="ant-dir")
    parser.add_argument("--task", type=int, default=0)
    parser.add_argument("--steps", type=int, default=60_000)
    parser.add_argument("--eval-interval", type=int, default=10_000)
    parser.add_argument("--algorithms", default="sac,crossq")
    args = parser.parse_args()
    from ssrl_core.collect import floor_returns
    from ssrl_core.envs import TaskEnv
    from ssrl_core.tasks import sample_sequence

    task = sample_sequence(args.family, 0).tasks[args.task]
    rand, zero = floor_returns(TaskEnv(args.family, task), 5, task.index)  # the collector's, for collector seed 0
    names = args.algorithms.split(",")
    results = {name: _curve(name, args.family, args.task, args.steps, args.eval_interval) for name in names}
    print(f"\n{task.name}: zero action {zero:.1f}, uniform random {rand:.1f}\n")
    print("| step | " + " | ".join(names) + " |\n|---:|" + "---:|" * len(names))
    for step in sorted(results[names[0]][0]):
        print(f"| {step:,} | " + " | ".join(f"{results[n][0].get(step, float('nan')):.1f}" for n in names) + " |")
    print("| env steps/s (evaluations excluded) | " + " | ".join(f"{results[n][1]:.1f}" for n in names) + " |")


if __name__ == "__main__":
    main()
