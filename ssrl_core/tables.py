"""The paper's tables (I-V) and Fig. 2 from method grids run on Ray, cached by resolved config.

One trial = one continual run of (method, seed, setting) on one task folder. Trials run
as Ray tasks (``num_cpus=1`` each): on a local Ray instance using this machine's cores
by default, or on a cluster given its address. A trial whose resolved config already has
a ``results.json`` in the cache is not run again.
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ssrl_core.continual import ContinualLearner, LearnConfig
from ssrl_core.metrics import plot_method_curves

log = logging.getLogger(__name__)

TABLES: dict[str, dict[str, Any]] = {
    "methods": {"title": "Comparison (Tables I/II)", "rows": [
        ("PackNet", "packnet", {}), ("EWC", "ewc", {}), ("CRIL", "cril", {}), ("Finetune", "finetune", {}),
        ("DGR", "dgr", {}), ("t-DGR", "t-dgr", {}), ("Multitask", "multitask", {}), ("SS-RL", "ss-rl", {})]},
    "ablations": {"title": "Ablations (Table III)", "rows": [
        ("Vanilla ER", "vanilla-er", {}), ("SS-RL w/o PCA", "ss-rl-no-pca", {}), ("SS-RL w/o MBTS", "ss-rl-no-mbts", {}),
        ("SS-RL", "ss-rl", {})]},
    "buffer": {"title": "Buffer size (Table IV)", "rows": [
        (f"SS-RL, buffer {n}", "ss-rl", {"buffer_size": n, "candidates": 4 * n}) for n in (50, 100, 150, 200, 300)]},
    "lambda": {"title": "Replay coefficient λ_r (Table V)", "rows": [
        (f"SS-RL, λ_r = {v}", "ss-rl", {"lambda_r": v}) for v in (0.3, 0.7, 1.0, 3.0, 5.0)]},
}
"""Row sets of the paper's tables: (label, method, config overrides)."""

RELATIVE_COST = {"ss-rl": 1.5, "ss-rl-no-pca": 1.5, "multitask": 1.3, "cril": 1.2, "vanilla-er": 1.1,
                 "ss-rl-no-mbts": 1.05, "t-dgr": 1.0, "dgr": 1.0, "ewc": 1.0, "packnet": 1.0, "finetune": 0.7}
"""Wall time of a trial relative to a plain one (measured at bench scale); longest trials are started first."""


@dataclass(frozen=True)
class Trial:
    """One run of the grid."""

    label: str
    bags: str
    config: dict[str, Any]

    @property
    def key(self) -> str:
        """Cache key: a hash of the resolved config and the data folder."""
        text = json.dumps({"bags": str(Path(self.bags).resolve()), "config": self.config}, sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


def grid(table: str, bags: str, scale: str, seeds: list[int], **overrides: Any) -> list[Trial]:
    """The trials of one table: every row × every seed."""
    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}; expected one of {', '.join(TABLES)}")
    trials = []
    for label, method, extra in TABLES[table]["rows"]:
        for seed in seeds:
            cfg = LearnConfig.for_scale(scale, **{**overrides, **extra, "method": method, "seed": seed}).validate()
            trials.append(Trial(label, str(Path(bags).resolve()), cfg.to_dict()))
    return trials


def run_trial(trial: Trial, cache: str) -> dict[str, Any]:
    """Run one trial into ``<cache>/<key>`` unless its results are there already."""
    import torch

    torch.set_num_threads(1)
    run_dir = Path(cache) / trial.key
    done = run_dir / "results.json"
    if done.exists():
        return {**json.loads(done.read_text()), "cached": True}
    results = ContinualLearner(trial.bags, run_dir, LearnConfig.from_dict(trial.config), progress=False).run()
    return {**results, "cached": False}


def run_grid(trials: list[Trial], cache: str, address: str | None = None, num_cpus: int | None = None) -> list[dict[str, Any]]:
    """Run the trials as Ray tasks and return their results in order."""
    import ray

    todo = [t for t in trials if not (Path(cache) / t.key / "results.json").exists()]
    todo.sort(key=lambda t: -RELATIVE_COST.get(t.config["method"], 1.0) * t.config["steps"])
    log.info("%d trials, %d cached, %d to run", len(trials), len(trials) - len(todo), len(todo))
    started = False
    if todo and not ray.is_initialized():
        ray.init(address=address, num_cpus=None if address else num_cpus, include_dashboard=False,
                 log_to_driver=False, logging_level=logging.WARNING)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(run_trial)
        pending = {t.key: remote.remote(t, str(Path(cache).resolve())) for t in todo}
        fresh = dict(zip(pending, ray.get(list(pending.values())))) if pending else {}
    finally:
        if started:
            ray.shutdown()
    out = []
    for t in trials:
        out.append(fresh.get(t.key) or {**json.loads((Path(cache) / t.key / "results.json").read_text()), "cached": True})
    return out


def _mean_std(values: list[float | None]) -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "–"
    return f"{np.mean(vals):.1f} ± {np.std(vals):.1f}" if len(vals) > 1 else f"{vals[0]:.1f}"


def write_table(table: str, trials: list[Trial], results: list[dict[str, Any]], out_dir: str | Path, name: str) -> Path:
    """Markdown and CSV in the paper's shape (PER ↑, BWT ↓, mean ± std over seeds) and the curves PNG."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[dict[str, Any]]] = {}
    for t, r in zip(trials, results):
        rows.setdefault(t.label, []).append(r)
    family = results[0]["family"]
    seeds = sorted({t.config["seed"] for t in trials})
    md = [f"# {TABLES[table]['title']}: {family}, {trials[0].bags}\n\n",
          f"Scale {trials[0].config['steps']} updates per task; seeds {seeds}; mean ± std over seeds.\n\n",
          f"| method | {family} PER ↑ | {family} BWT ↓ |\n|---|---:|---:|\n"]
    with open(out / f"{name}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "family", "seeds", "PER_mean", "PER_std", "BWT_mean", "BWT_std"])
        for label, rs in rows.items():
            per = [r["PER"] for r in rs]
            bwt = [r["BWT"] for r in rs]
            md.append(f"| {label} | {_mean_std(per)} | {_mean_std(bwt)} |\n")
            b = [v for v in bwt if v is not None]
            w.writerow([label, family, len(rs), np.mean(per), np.std(per), np.mean(b) if b else "", np.std(b) if b else ""])
    (out / f"{name}.md").write_text("".join(md))
    curves = {label: [r["curves"] for r in rs] for label, rs in rows.items()}
    plot_method_curves(curves, out / f"{name}-curves.png", f"{TABLES[table]['title']}, {family}")
    return out / f"{name}.md"


def trial_summary(trials: list[Trial], results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per trial: label, seed, cache key, PER, BWT, training seconds (sum of its phases), whether it came from the cache."""
    return [{"label": t.label, "seed": t.config["seed"], "key": t.key, "PER": r["PER"], "BWT": r["BWT"],
             "seconds": round(sum(r["timings"].values()), 1), "cached": r["cached"]}
            for t, r in zip(trials, results)]


__all__ = ["TABLES", "Trial", "grid", "run_grid", "run_trial", "write_table", "trial_summary"]
