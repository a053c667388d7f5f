"""The bench protocol's teachers against their floors, per task: is there anything to distil?

    .venv/bin/python benchmarks/bench_protocol.py --bags bags/cheetah-vel/mr [--seed 0] [--points 10000,20000,30000] [--alpha 2.5]

For every task of the folder: the returns of zero actions, uniform-random actions, the
data's mean and best episode, and the shared teacher μ_i (TD3+BC, bench settings) after
each number of updates in ``--points`` (evaluation episodes and reset seeds of the learner).
The teacher trained to the last point is written to the shared teacher cache, so a table
run afterwards with that budget reuses it. Writes Markdown and JSON next to ``--out``.
``--alpha 0`` probes behaviour cloning (TD3+BC's α = 0) instead; its files are named ``-alpha0``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ssrl_core.config import TD3BCConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bags", default="bags/cheetah-vel/mr")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--points", default="10000,20000,30000", help="teacher updates at which it is evaluated")
    parser.add_argument("--cache", default="runs/cache/teachers", help="shared teacher cache (ssrl table's)")
    parser.add_argument("--out", default="benchmarks/results", help="folder of the Markdown and JSON")
    parser.add_argument("--alpha", type=float, default=TD3BCConfig.alpha,
                        help=f"TD3+BC's α; 0 is behaviour cloning (default: {TD3BCConfig.alpha})")
    parser.add_argument("--tasks", default="", help="comma-separated task indices to train (default: all); others come from the JSON")
    args = parser.parse_args()
    import torch

    from ssrl_core.bag import load_task_folder
    from ssrl_core.config import LearnConfig
    from ssrl_core.evaluate import episode_returns
    from ssrl_core.networks import Normalizer
    from ssrl_core.tables import task_floors
    from ssrl_core.teachers import load_or_train, teacher_key

    torch.set_num_threads(1)
    points = [int(p) for p in args.points.split(",")]
    cfg = LearnConfig.for_scale("bench", teacher_steps=points[-1], seed=args.seed,
                                teacher=TD3BCConfig(alpha=args.alpha))
    seq, data = load_task_folder(args.bags)
    floor = task_floors(args.bags, args.seed, cfg.eval_episodes, cfg.max_episode_steps)
    family, quality = Path(args.bags).resolve().parent.name, Path(args.bags).name
    alpha = "" if args.alpha == TD3BCConfig.alpha else f"-alpha{args.alpha:g}"
    name = f"protocol-{family}-{quality}{alpha}-seed{args.seed}"
    out = Path(args.out)
    earlier = {}  # rows of an earlier run with the same teacher (by cache key) keep their learning curve
    if (out / f"{name}.json").exists():
        earlier = {r["key"]: r for r in json.loads((out / f"{name}.json").read_text())["rows"]}
    rows = []
    keys = set()
    for task, d, fl in zip(seq.tasks, data, floor):
        key = teacher_key(d, cfg.teacher, cfg.teacher_steps, cfg.batch_size, args.seed, task.index)
        keys.add(key)
        if key in earlier and all(str(p) in earlier[key]["teacher"] for p in points):
            rows.append({**earlier[key], **fl})
            continue
        if args.tasks and task.index not in [int(x) for x in args.tasks.split(",")]:
            continue
        norm, curve = Normalizer.fit(d.obs), {}

        def on_update(step: int, model) -> None:
            if step in points:
                act = lambda o: model.act(torch.from_numpy(norm(o))).numpy()  # noqa: E731
                curve[step] = float(np.mean(episode_returns(act, task, cfg.eval_episodes, args.seed * 1000,
                                                            cfg.max_episode_steps)))
                print(f"{task.name}: teacher after {step} updates {curve[step]:.1f}", flush=True)

        start = time.time()
        t = load_or_train(args.cache, d, task, cfg, on_update=on_update)  # cfg.seed is args.seed
        assert t is not None
        curve[points[-1]] = t.info["return"]
        rows.append({"task": task.name, "key": key, "transitions": len(d), **fl,
                     "teacher": {str(p): v for p, v in curve.items()}, "seconds": round(time.time() - start, 1)})
    out.mkdir(parents=True, exist_ok=True)
    if (out / f"{name}.json").exists():  # rows another run (other --tasks) added meanwhile are kept
        mine = {r["key"] for r in rows}
        earlier = {r["key"]: r for r in json.loads((out / f"{name}.json").read_text())["rows"]}
        names = {t.name for t in seq.tasks}  # a task this folder did not hold yet when the run began is kept too
        rows += [r for k, r in earlier.items() if k not in mine and (k in keys or r["task"] not in names)]
        rows.sort(key=lambda r: int(r["task"].rsplit("-", 1)[1]))
    (out / f"{name}.json").write_text(json.dumps({"bags": args.bags, "seed": args.seed, "rows": rows}, indent=1) + "\n")
    head = " | ".join(f"teacher {p // 1000}k" for p in points)
    md = [f"| {family} {quality.upper()} task | transitions | zero action | uniform random | data mean | data best | {head} | s |\n",
          "|---|---:|---:|---:|---:|---:|" + "---:|" * len(points) + "---:|\n"]
    for r in rows:
        # "–": not evaluated there (a cached teacher, or a run with other points)
        cells = " | ".join(f"{r['teacher'][str(p)]:.1f}" if str(p) in r["teacher"] else "–" for p in points)
        md.append(f"| {r['task']} | {r['transitions']} | {r['zero action']:.1f} | {r['uniform random']:.1f} | "
                  f"{r['data, mean episode']:.1f} | {r['data, best episode']:.1f} | {cells} | {r['seconds']:.0f} |\n")
    (out / f"{name}.md").write_text("".join(md))
    print("".join(md))


if __name__ == "__main__":
    main()
