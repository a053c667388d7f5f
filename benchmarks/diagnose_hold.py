"""Where an old head is held, and where it changes, over each later task.

For every finished trial of the given rows (result files, and run directories in ``runs/cache/<key>``), for each
task k ≥ 1 and old head j < k, with π_prev = π at the end of task k − 1 and π_k = π at the end of task k (the run's
``task<k>-phase3.pt`` checkpoints), this reports how much head j moved during task k,
``mean (π_k,j(s) − π_prev,j(s))²`` (the mean of Eq. 13's and the hold terms' squared error), on four sets of states:

* ``own_path``: the states head j of π_prev visits in MuJoCo over the learner's evaluation episodes (reset seeds
  ``seed*1000 + e``): where its return is earned when task k starts;
* ``model_path``: the states head j of π_prev reaches from every state of B_j in h = ``cril_rollout`` steps through a
  one-step model of task j, the pool ``ss-rl-pathhold`` holds head j on (all of B_j's states as starts, so nothing is
  drawn). The model is the one the ``--models`` row's run of the same seed fitted on D_j, shared by every row, so the
  rows differ only by their π;
* ``buffer``: the states of B_j (what Eq. 13 replays; for a row that keeps none, the ``--models`` row's B_j);
* ``jitter``: 4,096 states of B_j moved by N(0, σ_j² I), σ_j as ``ss-rl-jitter`` sets it (mean distance from a D_j
  state to its nearest B_j state, over √d), the pool that variant holds head j on (drawn with a fixed seed);
* ``generated``: 4,096 states drawn (with a fixed seed) from the VAE of D_j that the ``--generator`` row's run of the
  same seed kept (``ss-rl-vaehold``'s pool; DGR's generator), shared by every row as the model is;

a set whose row has no run of that seed (``--models``, ``--generator``) is left out of the record and shown as –;

where each held pool lies beside D_j (``pools``: the mean distance from a state of B_j, of the jittered pool and of
the generated pool to its nearest D_j state, and from a D_j state to its nearest pool state: on the data, and how much
of it the pool reaches); and the mean distance (normalised states) from a state of the own path to its nearest state of B_j, of the model path,
of the jittered pool and of D_j itself: whether a pool, or the data, lies where the head goes; and the same distance
from μ_j's own path (its MuJoCo states over the same episodes) to D_j: whether the teacher itself runs off its data.
Beside them: head j's return at the end of task k − 1 and of task k (the trial's matrix), so a row's loss of return
can be set beside where its head moved, and task j's floors over the same episodes (zero action, uniform random:
:func:`ssrl_core.tables.seed_floors`, cached in ``--cache``).

    .venv/bin/python benchmarks/diagnose_hold.py --bags cheetah-vel/m \\
        --rows "SS-RL|SS-RL+ (jittered replay; not the paper's)|SS-RL+ (own-path hold; not the paper's)" \\
        --results benchmarks/results/machine-replicate-zen4 --out benchmarks/results/machine-replicate-zen4
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from diagnose_replay import in_row_order, rollout  # noqa: E402  (the same evaluation episodes and row order)

from ssrl_core.bag import load_task_folder  # noqa: E402
from ssrl_core.baselines.cril import dynamics_from_state, model_rollout  # noqa: E402
from ssrl_core.baselines.generative import vae_from_state  # noqa: E402
from ssrl_core.baselines.replay import jitter_sigma  # noqa: E402
from ssrl_core.checkpoint import load_checkpoint  # noqa: E402
from ssrl_core.config import LearnConfig  # noqa: E402
from ssrl_core.policy import MultiHeadPolicy  # noqa: E402
from ssrl_core.selection import nearest_distance  # noqa: E402
from ssrl_core.tables import seed_floors, trial_files  # noqa: E402
from ssrl_core.teachers import load_or_train  # noqa: E402

SETS = ("own_path", "model_path", "buffer", "jitter", "generated")
NEAREST = ("buffer", "model_path", "jitter", "generated", "data")
"""What the own path's distance is measured to: four of ``SETS``, and D_j."""
POOLS = ("buffer", "jitter", "generated")
"""The pools whose place beside D_j is measured both ways."""
MODELS_ROW = "SS-RL+ (own-path hold; not the paper's)"
GENERATOR_ROW = "SS-RL+ (VAE-state hold; not the paper's)"
JITTER_POOL = 4096


def moved(before: MultiHeadPolicy, after: MultiHeadPolicy, head: int, states: np.ndarray) -> float:
    """``mean (after_head(s) − before_head(s))²`` over normalised ``states``."""
    s = torch.from_numpy(np.asarray(states, dtype=np.float32))
    with torch.no_grad():
        return float(((after(s, head) - before(s, head)) ** 2).mean())


def probe_sets(before: MultiHeadPolicy, head: int, buffer_raw: np.ndarray, data_raw: np.ndarray, model: Any,
               cfg: LearnConfig, task: Any, vae: Any = None) -> dict[str, np.ndarray]:
    """The sets of states (module docstring) and D_j, normalised for ``head``; without a ``model`` (or ``vae``) no
    model path (or generated pool)."""
    norm = before.normalizers[head]
    buf = norm(buffer_raw).astype(np.float32)
    data = norm(data_raw)
    _, _, _, path = rollout(before.numpy_head(head), task, cfg)
    sigma = jitter_sigma(data, buf)
    rng = np.random.default_rng(0)
    jitter = buf[rng.integers(len(buf), size=JITTER_POOL)] + sigma * rng.standard_normal((JITTER_POOL, buf.shape[1]))
    sets = {"own_path": norm(path).astype(np.float32), "buffer": buf, "jitter": jitter.astype(np.float32),
            "data": data.astype(np.float32)}
    if model is not None:
        reached, _ = model_rollout(model, lambda s: before(s, head), torch.from_numpy(buf), cfg.baselines.cril_rollout)
        sets["model_path"] = reached.reshape(-1, buf.shape[1]).numpy()
    if vae is not None:
        sets["generated"] = vae.sample(JITTER_POOL, torch.Generator().manual_seed(0)).numpy()
    return sets


def cell(value: float | None, digits: int) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def mean_of(values: list[float | None]) -> float | None:
    """The mean of the values there are (None where none is)."""
    there = [v for v in values if v is not None]
    return float(np.mean(there)) if there else None


def render(out: list[dict], rows: list[str]) -> str:
    lines = ["# Where an old head moves during each later task (`benchmarks/diagnose_hold.py`)", "",
             "Mean squared change of head j of π from the end of task k − 1 to the end of task k, on its own MuJoCo path at",
             "the task's start, on its model path from B_j (`ss-rl-pathhold`'s pool), on B_j, on B_j jittered",
             "(`ss-rl-jitter`'s pool) and on states drawn from a VAE of D_j (`ss-rl-vaehold`'s pool); the distance from",
             "its own path to the nearest state of B_j, of the model path, of the jittered pool, of the generated pool and",
             "of D_j (normalised states); its return at the end of task k − 1 → k, beside task j's floors (zero action,",
             "uniform random; in italics). –: no run of that seed to take the model or the VAE from.", "",
             "| row | seed | task k | head j | change: own path | model path | B_j | jittered | generated | own path → B_j | → model path | → jittered | → generated | → D_j | μ_j's path → D_j | return k−1 → k | *zero action* | *uniform random* |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|"]
    for r in out:
        c, d = r["change"], r["distance"]
        lines.append(f"| {r['label']} | {r['seed']} | {r['k']} | {r['j']} | " + " | ".join(cell(c.get(s), 4) for s in SETS)
                     + " | " + " | ".join(cell(d.get(s), 2) for s in NEAREST) + f" | {r['teacher_to_data']:.2f} | "
                     + f"{r['return_before']:.1f} → {r['return_after']:.1f} | *{r['zero_action']:.1f}* | *{r['uniform_random']:.1f}* |")
    lines += ["", "Per row and head j, means over seeds and later tasks k (the return change is summed over k: head j's loss",
              "from the end of its own task to the end), and head j's final return beside task j's floors (means over seeds):", "",
              "| row | head j | records | change: own path | model path | B_j | jittered | generated | own path / model path | own path → B_j | → model path | → jittered | → generated | → D_j | μ_j's path → D_j | return lost | final return | *zero action* | *uniform random* |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label in rows:
        for j in sorted({r["j"] for r in out if r["label"] == label}):
            rs = [r for r in out if r["label"] == label and r["j"] == j]
            ch = {s: mean_of([r["change"].get(s) for r in rs]) for s in SETS}
            di = {s: mean_of([r["distance"].get(s) for r in rs]) for s in NEAREST}
            ratio = None if ch["model_path"] is None else ch["own_path"] / ch["model_path"]
            seeds = sorted({r["seed"] for r in rs})
            lost = float(np.mean([sum(r["return_before"] - r["return_after"] for r in rs if r["seed"] == s) for s in seeds]))
            last = [max((r for r in rs if r["seed"] == s), key=lambda r: r["k"]) for s in seeds]  # head j at the end
            final = {f: float(np.mean([r[f] for r in last])) for f in ("return_after", "zero_action", "uniform_random")}
            lines.append(f"| {label} | {j} | {len(rs)} | " + " | ".join(cell(ch[s], 4) for s in SETS)
                         + f" | {cell(ratio, 2)} | " + " | ".join(cell(di[s], 2) for s in NEAREST)
                         + f" | {np.mean([r['teacher_to_data'] for r in rs]):.2f} | {lost:.1f} | {final['return_after']:.1f} | "
                         + f"*{final['zero_action']:.1f}* | *{final['uniform_random']:.1f}* |")
    lines += ["", "Where each pool lies beside D_j, per row and head j, means over seeds (normalised states): the mean distance",
              "from a pool state to its nearest D_j state (→ D_j: on the data or off it) and from a D_j state to its nearest",
              "pool state (D_j →: how much of the data the pool reaches); B_j and the pools are those of the end of task j.", "",
              "| row | head j | B_j → D_j | D_j → B_j | jittered → D_j | D_j → jittered | generated → D_j | D_j → generated |",
              "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for label in rows:
        for j in sorted({r["j"] for r in out if r["label"] == label}):
            rs = [r for r in out if r["label"] == label and r["j"] == j and "pools" in r]
            cells = [cell(mean_of([r["pools"].get(p, {}).get(way) for r in rs]), 2)
                     for p in POOLS for way in ("to_data", "from_data")]
            lines.append(f"| {label} | {j} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def pool_places(sets: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Per pool of ``sets`` (B_j, jittered, generated): mean distance from its states to D_j's, and from D_j's to its."""
    return {p: {"to_data": nearest_distance(sets[p], sets["data"]), "from_data": nearest_distance(sets["data"], sets[p])}
            for p in POOLS if p in sets}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", required=True, help="row labels, |-separated, in the report's order")
    ap.add_argument("--bags", required=True, help="the data folder of the trials, <family>/<quality>")
    ap.add_argument("--results", default="benchmarks/results/trials", help="trial result files (default: %(default)s)")
    ap.add_argument("--cache", default="runs/cache", help="run directories (default: %(default)s)")
    ap.add_argument("--models", default=MODELS_ROW, help="the row whose runs' task models give the model paths "
                                                       "(default: %(default)s)")
    ap.add_argument("--generator", default=GENERATOR_ROW, help="the row whose runs' VAEs of D_j give the generated pools "
                                                             "(default: %(default)s)")
    ap.add_argument("--out", default="benchmarks/results", help="where the Markdown and JSON go (default: %(default)s)")
    ap.add_argument("--name", default="", help="file name stem (default: hold-diagnostics-<family>-<quality>)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = [r.strip() for r in args.rows.split("|") if r.strip()]
    name = args.name or f"hold-diagnostics-{args.bags.replace('/', '-')}"
    records = [json.loads(p.read_text()) for p in trial_files(args.results)]
    records = [r for r in records if r["bags"] == args.bags]
    runs = lambda rec: Path(args.cache) / rec["key"] / "checkpoints"  # noqa: E731
    def last_state(label: str) -> dict[int, dict[str, Any]]:  # per seed, the method state a row's run ended with
        return {rec["config"]["seed"]: load_checkpoint(runs(rec) / "latest.pt")
                for rec in records if rec["label"] == label and (runs(rec) / "latest.pt").exists()}

    models, generators = last_state(args.models), last_state(args.generator)
    seq, data = load_task_folder(str(Path("bags") / args.bags))
    teacher_to_data: dict[tuple[int, int], float] = {}  # μ_j is shared by every row of its seed
    out = []
    for rec in in_row_order([r for r in records if r["label"] in rows], rows):
        cfg = LearnConfig.from_dict(rec["config"])
        ends = [runs(rec) / f"task{k}-phase3.pt" for k in range(len(seq))]
        if not all(p.exists() for p in ends):
            print(f"{rec['label']} seed {cfg.seed}: no run directory; skipped")
            continue
        own, gen = models.get(cfg.seed), generators.get(cfg.seed)
        if own is None:
            print(f"{rec['label']} seed {cfg.seed}: no {args.models} run of this seed; no model paths")
        cks = [load_checkpoint(p) for p in ends]
        floors = seed_floors(str(Path("bags") / args.bags), [cfg.seed], cfg.eval_episodes, cfg.max_episode_steps, args.cache)[0]
        pis = [MultiHeadPolicy.from_checkpoint_state(c["policy"]) for c in cks]
        for k in range(1, len(seq)):
            for j in range(k):
                model = None if own is None else dynamics_from_state(own["method_state"]["pathhold"][str(j)],
                                                                     cfg.baselines.generator_hidden, "cpu")
                vae = None if gen is None else vae_from_state(gen["method_state"]["vaehold"][str(j)],
                                                              cfg.baselines.generator_hidden)
                kept = (cks[k - 1].get("buffers") or {}).get(str(j)) or ((own or gen or {}).get("buffers") or {}).get(str(j))
                if kept is None:  # a row without B_j takes the models (or generator) row's; here there is none
                    print(f"{rec['label']} seed {cfg.seed}: no B_{j} of its own and no --models or --generator run; skipped")
                    continue
                sets = probe_sets(pis[k - 1], j, kept["obs"].numpy(), data[j].obs, model, cfg, seq[j], vae)
                if (cfg.seed, j) not in teacher_to_data:
                    teacher = load_or_train(Path(args.cache) / "teachers", data[j], seq[j], cfg)
                    assert teacher is not None
                    teacher_path = rollout(teacher.act_raw, seq[j], cfg)[3]
                    teacher_to_data[cfg.seed, j] = nearest_distance(pis[k - 1].normalizers[j](teacher_path), sets["data"])
                out.append({"label": rec["label"], "seed": cfg.seed, "k": k, "j": j,
                            "change": {s: moved(pis[k - 1], pis[k], j, sets[s]) for s in SETS if s in sets},
                            "distance": {s: nearest_distance(sets["own_path"], sets[s]) for s in NEAREST if s in sets},
                            "teacher_to_data": teacher_to_data[cfg.seed, j],
                            **({"pools": pool_places(sets)} if k == j + 1 else {}),  # the same pools at every later k
                            "return_before": rec["matrix"][k - 1][j], "return_after": rec["matrix"][k][j],
                            "zero_action": floors[j]["zero action"], "uniform_random": floors[j]["uniform random"]})
        print(rec["label"], cfg.seed, "done", flush=True)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / f"{name}.json").write_text(json.dumps(out, indent=1) + "\n")
    report = render(out, rows)
    (Path(args.out) / f"{name}.md").write_text(report)
    print(report)


if __name__ == "__main__":
    main()
