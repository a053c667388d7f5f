"""How close a task model's rollouts of head j, from B_j, come to the head's own MuJoCo path, by rollout length.

``ss-rl-pathhold`` holds an old head on the states it reaches from B_j in h = ``cril_rollout`` steps through a one-step
model of task j. For every trial of ``--row`` (a row that keeps those models, default the own-path hold), this takes π at
the end of task j (``task<j>-phase3.pt``, head j right after its own task), rolls head j out over the learner's
evaluation episodes in MuJoCo, and rolls it from every state of B_j through task j's model for up to ``--horizon``
steps. Per listed step it gives the mean distance (normalised states) from a state of the MuJoCo path to its nearest
model state of that step, and back: whether longer rollouts would reach where the head runs. Beside them, the head's
return over those episodes and task j's floors over the same episodes (zero action, uniform random;
:func:`ssrl_core.tables.seed_floors`, cached in ``--cache``).

    .venv/bin/python benchmarks/model_reach.py --bags cheetah-vel/m --results benchmarks/results/machine-replicate-zen4
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from diagnose_replay import rollout  # noqa: E402  (the learner's evaluation episodes)

from ssrl_core.bag import load_task_folder  # noqa: E402
from ssrl_core.baselines.cril import dynamics_from_state, model_rollout  # noqa: E402
from ssrl_core.checkpoint import load_checkpoint  # noqa: E402
from ssrl_core.config import LearnConfig  # noqa: E402
from ssrl_core.policy import MultiHeadPolicy  # noqa: E402
from ssrl_core.selection import nearest_distance  # noqa: E402
from ssrl_core.tables import seed_floors, trial_files  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bags", required=True, help="the data folder of the trials, <family>/<quality>")
    ap.add_argument("--results", default="benchmarks/results/trials", help="trial result files (default: %(default)s)")
    ap.add_argument("--cache", default="runs/cache", help="run directories (default: %(default)s)")
    ap.add_argument("--row", default="SS-RL+ (own-path hold; not the paper's)", help="the row (default: %(default)s)")
    ap.add_argument("--head", type=int, default=0, help="the head j (default: %(default)s)")
    ap.add_argument("--steps", default="1,10,25,50,100,200", help="rollout steps reported (default: %(default)s)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    steps = [int(x) for x in args.steps.split(",")]
    j = args.head
    seq, data = load_task_folder(str(Path("bags") / args.bags))
    records = [json.loads(p.read_text()) for p in trial_files(args.results)]
    print(f"| seed | head {j}'s return | *zero action* | *uniform random* | own path → B_{j} | "
          + " | ".join(f"step {h}: path → model, model → path" for h in steps) + " |")
    print("|---:|---:|---:|---:|---:|" + "---:|" * len(steps))
    for rec in sorted((r for r in records if r["label"] == args.row and r["bags"] == args.bags), key=lambda r: r["config"]["seed"]):
        cfg = LearnConfig.from_dict(rec["config"])
        run = Path(args.cache) / rec["key"] / "checkpoints"
        if not (run / "latest.pt").exists():
            print(f"seed {cfg.seed}: no run directory {run.parent}; skipped", file=sys.stderr)
            continue
        after, end = load_checkpoint(run / f"task{j}-phase3.pt"), load_checkpoint(run / "latest.pt")
        pi = MultiHeadPolicy.from_checkpoint_state(after["policy"])
        model = dynamics_from_state(end["method_state"]["pathhold"][str(j)], cfg.baselines.generator_hidden, "cpu")
        norm = pi.normalizers[j]
        buf = torch.from_numpy(norm(after["buffers"][str(j)]["obs"].numpy()).astype(np.float32))
        ret, _, _, visited = rollout(pi.numpy_head(j), seq[j], cfg)
        path = norm(visited).astype(np.float32)
        floors = seed_floors(str(Path("bags") / args.bags), [cfg.seed], cfg.eval_episodes, cfg.max_episode_steps, args.cache)[0][j]
        reached, _ = model_rollout(model, lambda s: pi(s, j), buf, max(steps))
        cells = []
        for h in steps:
            states = reached[:, h - 1].numpy()
            ok = np.isfinite(states).all(1) & (np.abs(states).max(1) < 1e3)  # a rollout that diverged is left out
            cells.append(f"{nearest_distance(path, states[ok]):.2f}, {nearest_distance(states[ok], path):.2f}"
                         + ("" if ok.all() else f" ({ok.mean():.0%} kept)"))
        print(f"| {cfg.seed} | {ret:.1f} | *{floors['zero action']:.1f}* | *{floors['uniform random']:.1f}* | "
              f"{nearest_distance(path, buf.numpy()):.2f} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
