"""Learner throughput per device, side by side in one run: the CPU (1 torch thread) and every CUDA GPU torch sees.

    .venv/bin/python benchmarks/bench_device.py [--steps 2000] [--bag bags/cheetah-vel/mr/task-0.mcap]

* TD3+BC updates/s of the teacher μ_i (:func:`ssrl_core.teachers.train_teacher`: data on the
  device once, batches drawn there, batch 256, 256×256 networks);
* dynamics-ensemble updates/s (7 members, 4×200, batch 256) of the stitching models;
* the paper protocol's teacher and π updates of one family's Table I (11 rows share each
  task's teacher: 5 teachers × 150k updates, then 11 rows × 5 tasks × 150k π updates),
  extrapolated from the measured rates, per device. An extrapolation, not a measured wall time.

Writes ``benchmarks/results/device-throughput.md`` and prints it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ssrl_core.bag import read_transitions  # noqa: E402
from ssrl_core.config import DynamicsConfig, TD3BCConfig  # noqa: E402
from ssrl_core.device import describe, resolve_device  # noqa: E402
from ssrl_core.dynamics import train_ensemble  # noqa: E402
from ssrl_core.machine import cpu_model  # noqa: E402
from ssrl_core.teachers import train_teacher  # noqa: E402

PAPER_STEPS, TASKS, ROWS = 150_000, 5, 11


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def td3bc_rate(data, steps: int, device: torch.device) -> float:
    train_teacher(data, TD3BCConfig(), 50, 256, 0, device=device)  # warm-up (kernels, allocator)
    _sync(device)
    t = time.perf_counter()
    train_teacher(data, TD3BCConfig(), steps, 256, 0, device=device)
    _sync(device)
    return steps / (time.perf_counter() - t)


def ensemble_rate(data, steps: int, device: torch.device) -> float:
    cfg = DynamicsConfig(max_updates=steps, eval_every=10 * steps)  # no early stop inside the timing
    _sync(device)
    t = time.perf_counter()
    train_ensemble(data.obs, data.next_obs, cfg, 0, device=device)
    _sync(device)
    return steps / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bag", default="bags/cheetah-vel/mr/task-0.mcap")
    ap.add_argument("--steps", type=int, default=2000, help="timed updates per measure (default: 2000)")
    ap.add_argument("--out", default="benchmarks/results/device-throughput.md")
    args = ap.parse_args()
    torch.set_num_threads(1)
    data, _ = read_transitions(args.bag)
    devices = [resolve_device("cpu")] + [torch.device(f"cuda:{i}") for i in range(torch.cuda.device_count())]
    lines = [f"# Learner throughput per device\n\nMachine: {cpu_model()}, torch {torch.__version__}, 1 CPU thread; "
             f"data {args.bag} ({len(data)} transitions); {args.steps} timed updates per measure.\n\n",
             "| device | TD3+BC updates/s | ensemble updates/s | paper Table I, one family (extrapolated h) |\n"
             "|---|---:|---:|---:|\n"]
    rates = {}
    for dev in devices:
        td3, ens = td3bc_rate(data, args.steps, dev), ensemble_rate(data, max(50, args.steps // 4), dev)
        # π distillation costs about one TD3+BC update per update (one actor forward/backward plus a teacher forward).
        hours = (TASKS * PAPER_STEPS / td3 + ROWS * TASKS * PAPER_STEPS / td3) / 3600
        rates[str(dev)] = td3
        lines.append(f"| {describe(dev)} | {td3:,.0f} | {ens:,.0f} | {hours:,.1f} |\n")
    if len(devices) == 1:
        lines.append("\nNo CUDA GPU on this machine: only the CPU row.\n")
    else:
        lines.append("\n" + "; ".join(f"{k}: {v / rates['cpu']:.1f}× the CPU's TD3+BC rate" for k, v in rates.items()
                                      if k != "cpu") + ".\n")
    text = "".join(lines)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    print(text)


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
