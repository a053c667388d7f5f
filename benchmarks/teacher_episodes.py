"""One shared teacher μ_i episode by episode: its return, length and whether it fell.

    .venv/bin/python benchmarks/teacher_episodes.py --bags bags/ant-dir/mr --task 0 --teacher-steps 100000 --episodes 10

Loads μ_i from the shared teacher cache (trains it there when absent, as the tables would)
and runs ``--episodes`` episodes with reset seeds ``seed*1000 + k``, the learner's evaluation
seeds, so the first ``eval_episodes`` are the ones behind the teacher's recorded return.
A fall is an episode the environment terminated before its time limit. It also prints how
far μ_i's actions lie from the data's on the data's states (mean squared difference, the
behaviour-cloning term of TD3+BC), so a teacher that the Q term pulled off its data shows it.
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bags", default="bags/ant-dir/mr")
    parser.add_argument("--task", type=int, default=0)
    parser.add_argument("--teacher-steps", type=int, default=0, help="the teacher's budget (0: the family's bench budget)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--cache", default="runs/cache/teachers", help="shared teacher cache (ssrl table's)")
    args = parser.parse_args()
    import torch

    from ssrl_core.bag import load_task_folder
    from ssrl_core.config import LearnConfig
    from ssrl_core.evaluate import episode_records
    from ssrl_core.teachers import load_or_train

    torch.set_num_threads(1)
    seq, data = load_task_folder(args.bags)
    extra = {"teacher_steps": args.teacher_steps} if args.teacher_steps else {}
    cfg = LearnConfig.for_scale("bench", seq.family, seed=args.seed, **extra)
    task = seq.tasks[args.task]
    teacher = load_or_train(args.cache, data[args.task], task, cfg)
    assert teacher is not None
    print(f"{task.name}, teacher of {cfg.teacher_steps} updates (seed {args.seed}); recorded return {teacher.info['return']:.1f}")
    gap = float(np.mean((teacher.act_raw(data[args.task].obs) - data[args.task].actions) ** 2))
    print(f"mean squared difference from the data's actions on its {len(data[args.task].obs)} states: {gap:.3f}")
    records = episode_records(teacher.act_raw, task, args.episodes, args.seed * 1000, cfg.max_episode_steps)
    for k, (total, steps, fell) in enumerate(records):
        print(f"episode {k}: return {total:.1f}, {steps} steps{', fell' if fell else ''}")
    returns = [total for total, _, _ in records]
    print(f"mean {np.mean(returns):.1f} over {args.episodes} episodes")


if __name__ == "__main__":
    main()
