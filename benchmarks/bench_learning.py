"""Learning quality at a scale: SS-RL next to Finetune (λ_r = 0) and Multitask, one run script.

    .venv/bin/python benchmarks/bench_learning.py [--bags bags/cheetah-vel/mr] [--scale bench] [--jobs 2]

Each method runs in its own process (``--jobs`` at a time, one torch thread each) into
``runs/bench-<method>``; the script then writes ``benchmarks/results/learning-<scale>.md``
with the a[i][j] matrices, PER and BWT side by side, and the wall time of each run.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ssrl_core.config import LearnConfig  # noqa: E402
from ssrl_core.continual import ContinualLearner  # noqa: E402
from ssrl_core.machine import cpu_model  # noqa: E402
from ssrl_core.metrics import matrix_markdown  # noqa: E402

METHODS = ("ss-rl", "finetune", "multitask")


def _run(args: tuple[str, str, str, int]) -> dict:
    method, bags, scale, seed = args
    start = time.time()
    results = ContinualLearner(bags, f"runs/bench-{scale}-{method}-seed{seed}", LearnConfig.for_scale(scale, method=method, seed=seed),
                               progress=False).run()
    results["wall_s"] = round(time.time() - start, 1)
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bags", default="bags/cheetah-vel/mr")
    parser.add_argument("--scale", default="bench")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--methods", default=",".join(METHODS))
    args = parser.parse_args()
    methods = args.methods.split(",")
    start = time.time()
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        results = dict(zip(methods, pool.map(_run, [(m, args.bags, args.scale, args.seed) for m in methods], chunksize=1)))
    cfg = LearnConfig.for_scale(args.scale)
    names = [t["family"] + f"-{t['index']}" for t in results[methods[0]]["sequence"]["tasks"]]
    lines = [f"# Learning quality, {args.scale} scale, {args.bags}, seed {args.seed}\n\n",
             f"Machine: {cpu_model()}, {os.cpu_count()} cores, no GPU; {args.jobs} runs at a time, 1 torch thread each; "
             f"total wall time {time.time() - start:.0f} s.\n",
             f"Budget per method: {cfg.steps} phase-1 updates per task (batch {cfg.batch_size}), buffer {cfg.buffer_size} "
             f"trajectories of ≤ {cfg.segment_length} steps, {cfg.eval_episodes} evaluation episodes of {cfg.max_episode_steps} steps.\n\n",
             "| method | PER ↑ | BWT ↓ | wall time (s) |\n|---|---:|---:|---:|\n"]
    for m in methods:
        r = results[m]
        bwt = "–" if r["BWT"] is None else f"{r['BWT']:.1f}"
        lines.append(f"| {m} | {r['PER']:.1f} | {bwt} | {r['wall_s']:.0f} |\n")
    for m in methods:
        lines += [f"\n## {m}: a[i][j]\n\n", matrix_markdown(results[m]["matrix"], names)]
        if results[m].get("stitching"):
            lines.append("\n| task | stitching events | replaced | mean return D | mean return D̂ |\n|---|---:|---:|---:|---:|\n")
            lines += [f"| {k} | {v['events']} | {v['replaced']} / {v['trajectories']} | {v['return_D']:.1f} | {v['return_D_hat']:.1f} |\n"
                      for k, v in results[m]["stitching"].items()]
    out = Path("benchmarks/results") / f"learning-{args.scale}.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("".join(lines))
    (out.with_suffix(".json")).write_text(json.dumps({m: {k: results[m][k] for k in ("PER", "BWT", "matrix", "wall_s")} for m in methods}, indent=2))
    print("".join(lines))


if __name__ == "__main__":
    main()
