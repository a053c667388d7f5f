"""Do later tasks' states cover an earlier task's data better than its own small buffer does?

For each earlier task j of one or more bag folders, the mean distance from states of D_j to the
nearest state of three candidate sets, all in D_j's own normalised units (the Normalizer that
head j uses, TD3+BC's statistics of D_j):

* ``buffer``: ``--buffer`` trajectories of D_j drawn uniformly (Vanilla ER's B_j, the bench
  scale's size and segment length), mean over ``--draws`` draws;
* ``next``: every state of D_{j+1}, the task being learned when head j is first at risk;
* ``later``: every state of D_{j+1}, …, D_{N-1}.

It is computed from the bags alone, with no training. It answers one question before a variant is
built: could holding each old head to π-before-the-task on the current task's own states (no
storage) reach the states of D_j that Eq. (13)'s replay of B_j does not? Only if ``next`` or
``later`` lies nearer D_j than ``buffer`` does.

    .venv/bin/python benchmarks/cross_task_coverage.py --bags cheetah-vel/m,walker-dir/m \\
        --out benchmarks/results/machine-replicate-zen4 --name cross-task-coverage-m
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from ssrl_core.bag import load_task_folder
from ssrl_core.config import LearnConfig
from ssrl_core.networks import Normalizer
from ssrl_core.selection import nearest_distance, random_select, split_trajectories

def coverage(data: list, buffer: int, segment: int, samples: int, draws: int, seed: int) -> list[dict]:
    """One record per earlier task j of ``data`` (TransitionArrays, in task order): the three distances."""
    out = []
    for j in range(len(data) - 1):
        norm = Normalizer.fit(data[j].obs)
        own = norm(data[j].obs)
        rng = np.random.default_rng(seed + j)
        probe = own[rng.choice(len(own), min(samples, len(own)), replace=False)]
        trajs = split_trajectories(data[j], segment)
        drawn = [nearest_distance(probe, norm(np.concatenate([trajs[i].obs for i in random_select(trajs, buffer, seed + d)])))
                 for d in range(draws)]
        out.append({"task": j, "buffer": float(np.mean(drawn)), "buffer_draws": drawn,
                    "next": nearest_distance(probe, norm(data[j + 1].obs)),
                    "later": nearest_distance(probe, norm(np.concatenate([d.obs for d in data[j + 1:]]))),
                    "states": {"D_j": len(own), "probe": len(probe), "buffer": buffer * segment,
                               "next": len(data[j + 1].obs), "later": int(sum(len(d.obs) for d in data[j + 1:]))}})
    return out


def render(report: dict[str, list[dict]], args: dict) -> str:
    md = ["# Distance from D_j to the nearest state of B_j-sized random buffers and of later tasks' data\n\n",
          f"Mean distance (D_j's normalised units) from {args['samples']} states of D_j to the nearest state of each set; "
          f"`buffer`: {args['buffer']} random trajectories of {args['segment']} steps (mean of {args['draws']} draws). "
          "Bags only, no training (`benchmarks/cross_task_coverage.py`). These are distances between state sets, not "
          "returns of a policy, so the return floors (zero action, uniform random, the data's mean episode) have no row "
          "here; they stand beside every learning result in the tables.\n\n",
          "| bags | task j | buffer (B_j-sized, random) | all of D_{j+1} | all of D_{j+1}, …, D_{N-1} | nearer than the buffer |\n",
          "|---|---:|---:|---:|---:|---|\n"]
    for bags, recs in report.items():
        for r in recs:
            nearer = [s for s in ("next", "later") if r[s] < r["buffer"]]
            md.append(f"| {bags} | {r['task']} | {r['buffer']:.3f} | {r['next']:.3f} | {r['later']:.3f} | "
                      f"{', '.join(nearer) or 'neither'} |\n")
    return "".join(md)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    bench = LearnConfig.for_scale("bench")
    ap.add_argument("--bags", default="cheetah-vel/m,walker-dir/m", help="comma-separated <family>/<quality> (default: %(default)s)")
    ap.add_argument("--buffer", type=int, default=bench.buffer_size, help="trajectories per random buffer (default: the bench scale's, %(default)s)")
    ap.add_argument("--segment", type=int, default=bench.segment_length, help="steps per trajectory (default: the bench scale's, %(default)s)")
    ap.add_argument("--samples", type=int, default=4000, help="states of D_j measured (default: %(default)s)")
    ap.add_argument("--draws", type=int, default=3, help="random buffers drawn per task (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the draws (default: %(default)s)")
    ap.add_argument("--out", default="benchmarks/results", help="where the Markdown and JSON go (default: %(default)s)")
    ap.add_argument("--name", default="cross-task-coverage", help="file name stem (default: %(default)s)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    report = {}
    for bags in args.bags.split(","):
        try:
            _, data = load_task_folder(Path("bags") / bags)
        except ValueError as e:  # one line naming the folder or file and what is wrong
            raise SystemExit(str(e)) from None
        report[bags] = coverage(data, args.buffer, args.segment, args.samples, args.draws, args.seed)
    settings = {k: getattr(args, k) for k in ("buffer", "segment", "samples", "draws", "seed")}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.name}.json").write_text(json.dumps({"settings": settings, "tasks": report}, indent=1) + "\n")
    md = render(report, settings)
    (out / f"{args.name}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
