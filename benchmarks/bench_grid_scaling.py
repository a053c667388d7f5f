"""What more CPUs buy a grid: the wall time of one smoke grid on a local Ray instance of 1 and of 2 CPUs, side by side.

    .venv/bin/python benchmarks/bench_grid_scaling.py [--bags bags/cheetah-vel/mr] [--cpus 1,2]

The same trials (Table III's rows at smoke scale, seeds 0 and 1, 5 tasks each; shared teachers
first) run from an empty cache for every CPU count. Run it on an otherwise idle machine: the
result is a wall time. Writes ``benchmarks/results/grid-scaling.md``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ssrl_core.machine import cpu_model  # noqa: E402
from ssrl_core.tables import grid, run_grid  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bags", default="bags/cheetah-vel/mr")
    ap.add_argument("--cpus", default="1,2", help="CPU counts of the local Ray instance (default: 1,2)")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--out", default="benchmarks/results/grid-scaling.md")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    trials = grid("ablations", args.bags, "smoke", seeds)
    rows = []
    for cpus in [int(c) for c in args.cpus.split(",")]:
        work = Path(tempfile.mkdtemp(prefix="grid-scaling-"))
        start = time.time()
        run_grid(trials, str(work / "cache"), num_cpus=cpus, results_dir=work / "trials")
        rows.append((cpus, time.time() - start))
        shutil.rmtree(work, ignore_errors=True)
        print(f"{cpus} CPU(s): {rows[-1][1]:.1f} s", flush=True)
    base = rows[0][1]
    text = [f"# Grid wall time against CPUs\n\nMachine: {cpu_model()}, {os.cpu_count()} cores; {len(trials)} trials "
            f"(Table III rows at smoke scale on {args.bags}, seeds {args.seeds}), shared teachers first, empty cache each time.\n\n",
            "A timing, not a learning result: the trials' returns are not compared here, so the floor rows "
            "(zero action, uniform random, data, teachers) of the learning tables do not apply.\n\n",
            "| CPUs of the Ray instance | wall time (s) | speed-up |\n|---:|---:|---:|\n"]
    text += [f"| {c} | {t:.1f} | {base / t:.2f}× |\n" for c, t in rows]
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("".join(text))
    print("".join(text))


if __name__ == "__main__":
    main()
