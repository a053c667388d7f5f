"""How much of a row's spread over seeds its own evaluation episodes leave: PER's and BWT's standard errors per trial.

A trial scores head i after task r by the mean of ``eval_episodes`` (K, 5 at bench) episodes with reset
seeds ``seed*1000 + k``, the entry a[r][i] of its matrix; PER is the mean of the last row and BWT the mean
of a[i][i] − a[N][i] over the old heads (Eq. 14). Its result file keeps the returns behind every entry
(``episodes``). From them alone, with nothing rolled out, this gives per trial:

- the standard error of PER, √(Σ_i s²(a[N][i]'s episodes) / K) / N, heads taken as independent;
- the standard error of BWT, paired by episode: a[i][i] and a[N][i] are evaluated on the same reset
  seeds, so head i's loss on episode k is e_ii[k] − e_Ni[k], and the s.e. is
  √(Σ_i s²(those K losses) / K) / (N − 1). A head that never changes (PackNet's) adds 0.

Per row: mean ± std over seeds, the root mean square of its trials' standard errors, the share of
the variance over seeds that the evaluation alone would leave (rms s.e.² / std², capped nowhere: above
1 the seeds agree more than their evaluation can tell), and the smallest difference from a row of the
same evaluation noise that the tables' test (Welch's t > 2, n seeds a side) could resolve if the
evaluation were the only noise, 2·√(2/n)·rms s.e.; beside them the teachers' ceiling and the tables' floors
(zero action, uniform random, the data's mean episode; cached in ``--cache``). The tables and their evaluation are not changed:
this is a diagnostic beside them.

    .venv/bin/python benchmarks/evaluation_noise.py --results benchmarks/results/machine-replicate --bags ant-dir/mr
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from ssrl_core.config import LearnConfig
from ssrl_core.tables import ceiling_row, floors, mean_std, teacher_sets, trial_files


def _se_of_mean(groups: list[np.ndarray]) -> float:
    """The standard error of the mean over ``groups`` of each group's mean, the groups independent."""
    return math.sqrt(sum(g.var(ddof=1) / len(g) for g in groups)) / len(groups)


def trial_noise(record: dict) -> dict | None:
    """PER, BWT and their standard errors over the evaluation episodes of one result file; None without episodes."""
    episodes, matrix = record.get("episodes"), record["matrix"]
    if not episodes:
        return None
    last = len(matrix) - 1
    final = [np.asarray(episodes[last][i], float) for i in range(last + 1)]
    out = {"label": record["label"], "seed": record["config"]["seed"], "PER": record["PER"], "PER_se": _se_of_mean(final),
           "BWT": record["BWT"], "BWT_se": None, "episodes": len(final[0])}
    if last >= 1:
        losses = [np.asarray(episodes[i][i], float) - final[i] for i in range(last)]  # paired by reset seed
        out["BWT_se"] = _se_of_mean(losses)
    return out


def _rms(values: list[float]) -> float:
    return math.sqrt(float(np.mean(np.square(values))))


def row_noise(trials: list[dict], field: str) -> dict | None:
    """Per row: the values over seeds, their std, the rms per-trial s.e., the evaluation's share and the smallest
    difference its evaluation alone lets Welch's t > 2 resolve at this many seeds a side."""
    values = [t[field] for t in trials if t[field] is not None]
    ses = [t[f"{field}_se"] for t in trials if t[f"{field}_se"] is not None]
    if not values or not ses:
        return None
    std = float(np.std(values, ddof=1)) if len(values) > 1 else None
    rms = _rms(ses)
    share = None if not std else rms ** 2 / std ** 2
    return {"values": values, "std": std, "rms_se": rms, "share": share,
            "resolvable": 2 * math.sqrt(2 / len(values)) * rms}


def render(noise: list[dict], skipped: list[str], source: str, floor_rows: dict[str, list[float]] | None = None) -> str:
    """Markdown: a line per trial, then per row for PER and BWT, beside ``floor_rows`` (name → PER-like values over
    seeds: the teachers' ceiling and the tables' floors)."""
    labels = list(dict.fromkeys(t["label"] for t in noise))
    k = sorted({t["episodes"] for t in noise})
    md = [f"# Evaluation noise of the trials in `{source}`\n\n",
          f"From the stored returns of each matrix entry ({', '.join(map(str, k))} episodes each); nothing rolled out. "
          "BWT's standard error is paired by reset seed (a[i][i] and a[N][i] share their episodes' reset seeds).\n\n",
          "| row | seed | PER | s.e. of PER | BWT | s.e. of BWT |\n|---|---:|---:|---:|---:|---:|\n"]
    for t in sorted(noise, key=lambda t: (labels.index(t["label"]), t["seed"])):
        bwt = "–" if t["BWT"] is None else f"{t['BWT']:.1f}"
        bse = "–" if t["BWT_se"] is None else f"{t['BWT_se']:.1f}"
        md.append(f"| {t['label']} | {t['seed']} | {t['PER']:.1f} | {t['PER_se']:.1f} | {bwt} | {bse} |\n")
    md.append("\nPer row: mean ± std over seeds; the root mean square of its trials' standard errors; the share of the "
              "variance over seeds that the evaluation alone leaves (rms s.e.² / std²); the smallest difference from a row "
              "with the same evaluation noise that Welch's t > 2 could resolve at this many seeds a side if the evaluation "
              "were the only noise (2·√(2/n)·rms s.e.).\n\n"
              "| row | seeds | PER | rms s.e. | share | resolvable | BWT | rms s.e. | share | resolvable |\n"
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    for label in labels:
        trials = [t for t in noise if t["label"] == label]
        cells = []
        for field in ("PER", "BWT"):
            r = row_noise(trials, field)
            cells += ["–"] * 4 if r is None else [
                mean_std(r["values"]), f"{r['rms_se']:.1f}", "–" if r["share"] is None else f"{r['share']:.2f}",
                f"{r['resolvable']:.1f}"]
        md.append(f"| {label} | {len(trials)} | " + " | ".join(cells) + " |\n")
    for name, values in (floor_rows or {}).items():
        md.append(f"| *{name}* | {len(values)} | {mean_std(values)} | " + " | ".join(["–"] * 7) + " |\n")
    if skipped:
        md.append("\nWithout the episodes' returns (written before the files kept them), left out: "
                  + ", ".join(skipped) + ".\n")
    return "".join(md)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default="benchmarks/results/machine-replicate", help="trial result files (default: %(default)s)")
    ap.add_argument("--bags", default="ant-dir/mr", help="the trials' data folder, <family>/<quality> (default: %(default)s)")
    ap.add_argument("--cache", default="runs/cache", help="where the tables' floors are kept (default: %(default)s)")
    ap.add_argument("--out", default="", help="Markdown file to write (default: print only)")
    args = ap.parse_args()
    noise, skipped, records = [], [], []
    for path in trial_files(args.results):
        try:
            record = json.loads(path.read_text())
            if record["bags"] != args.bags:
                continue
            t = trial_noise(record)
            records.append(record)
        except (ValueError, KeyError, TypeError, IndexError) as exc:
            raise SystemExit(f"{path}: not a trial result file ({type(exc).__name__}: {exc})") from None
        if t is None:
            skipped.append(f"{record['label']} seed {record['config']['seed']} (`{path.name}`)")
        else:
            noise.append(t)
    if not noise:
        raise SystemExit(f"{args.results}: no result file of {args.bags} keeps its episodes' returns")
    cfg = LearnConfig.from_dict(records[0]["config"])
    floor_rows = {**ceiling_row(teacher_sets(records)),
                  **floors(str(Path("bags") / args.bags), sorted({r["config"]["seed"] for r in records}), cfg.eval_episodes,
                           cfg.max_episode_steps, args.cache)}
    report = render(noise, skipped, f"{args.results}, {args.bags}", floor_rows)
    if args.out:
        Path(args.out).write_text(report)
        print(args.out)
    print(report)


if __name__ == "__main__":
    main()
