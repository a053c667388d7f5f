"""Which of an old head's errors follows its return: rank correlations over diagnosed trials.

Reads every ``replay-diagnostics-<family>-<quality>*.json`` file that
``benchmarks/diagnose_replay.py`` wrote for one set of bags, keeps one record per
(row, seed, old task j), merged where two files diagnosed the same trial, and reports per
old task j the Spearman rank correlation, over all rows and seeds, between each measure and
head j's final return (the last row of the Eq. 14 matrix). Tasks are kept apart because their returns are on different scales.
Rows that keep no buffer have no ``mse_buffer`` or ``coverage`` and take no part in those.
Beside the correlations, each old head's floors: the records' final returns against the
teacher μ_j (its ceiling), zero action and uniform random (the records' own floors, means
over seeds) and the data's mean episode of task j (``bags/<bags>``).

    .venv/bin/python benchmarks/error_vs_return.py --bags cheetah-vel/m --out benchmarks/results
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ssrl_core.bag import load_task_folder

MEASURES = ("mse_buffer", "mse_data", "mse_teacher_path", "mse_own_path", "coverage", "trunk_drift")


def ranks(v) -> np.ndarray:
    """Ranks from 0, ties given their mean rank (rows that share a buffer share its coverage)."""
    v = np.asarray(v, dtype=float)
    r = np.empty(len(v))
    r[np.argsort(v, kind="stable")] = np.arange(len(v))
    for u in np.unique(v):
        r[v == u] = r[v == u].mean()
    return r


def spearman(x, y) -> float:
    """Spearman's ρ: the correlation of the ranks."""
    return float(np.corrcoef(ranks(x), ranks(y))[0, 1])


def records(results: Path, bags: str) -> dict:
    stem = "replay-diagnostics-" + bags.replace("/", "-")
    out = {}
    for f in sorted(results.glob(stem + "*.json")):
        rest = f.name[len(stem):]
        if rest[:1] not in (".", "-"):  # so that cheetah-vel/m does not read cheetah-vel-mr's files
            continue
        for r in json.loads(f.read_text()):  # a trial diagnosed twice: older files lack some measures
            out.setdefault((r["label"], r["seed"], r["task"]), {}).update({k: v for k, v in r.items() if v is not None})
    return out


def table(recs: dict) -> str:
    tasks = sorted({k[2] for k in recs})
    rows = ["| measure | " + " | ".join(f"head {j}: ρ (pairs)" for j in tasks) + " |",
            "|---|" + "---:|" * len(tasks)]
    for m in MEASURES:
        cells = []
        for j in tasks:
            rs = [r for k, r in recs.items() if k[2] == j and r.get(m) is not None]
            cells.append(f"{spearman([r[m] for r in rs], [r['final_return'] for r in rs]):+.2f} ({len(rs)})"
                         if len(rs) >= 5 else "–")
        rows.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


def head_floors(recs: dict, bags: Path) -> str:
    """Per old head: its records' final returns and the floors they count against."""
    _, data = load_task_folder(bags)
    rows = ["| old head | final return (min, mean, max over records) | *teacher μ_j (ceiling)* | *zero action* | "
            "*uniform random* | *data, mean episode* |", "|---|---|---:|---:|---:|---:|"]
    for j in sorted({k[2] for k in recs}):
        rs = [r for k, r in recs.items() if k[2] == j]
        by_seed = {r["seed"]: r for r in rs}  # a seed's teacher and floors are the same in every row
        final = [r["final_return"] for r in rs]
        seed_mean = {f: float(np.mean([r[f] for r in by_seed.values()]))
                     for f in ("teacher_return", "zero_action", "uniform_random")}
        rows.append(f"| {j} | {min(final):.1f}, {np.mean(final):.1f}, {max(final):.1f} | *{seed_mean['teacher_return']:.1f}* | "
                    f"*{seed_mean['zero_action']:.1f}* | *{seed_mean['uniform_random']:.1f}* | "
                    f"*{np.mean(data[j].whole_episode_returns()):.1f}* |")
    return "\n".join(rows) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--bags", required=True, help="family/quality, as given to diagnose_replay.py")
    ap.add_argument("--out", default="benchmarks/results", help="where the diagnostics files are and the table goes")
    ap.add_argument("--data", default="bags", help="the folder that holds <family>/<quality>, for the data's mean episode")
    a = ap.parse_args()
    out = Path(a.out)
    recs = records(out, a.bags)
    if not recs:
        raise SystemExit(f"{out}: no replay-diagnostics files for {a.bags}")
    labels = sorted({k[0] for k in recs})
    text = (f"# Old heads' errors against their final return: {a.bags}\n\n"
            f"Spearman ρ per old head over {len(recs)} (row, seed, head) records of {len(labels)} rows "
            f"({', '.join(labels)}); negative: the larger the error, the lower the return.\n\n" + table(recs)
            + "\nThe returns these records end at, against their floors (floors in italics; teacher, zero action and "
            "uniform random: means over seeds):\n\n" + head_floors(recs, Path(a.data) / a.bags))
    path = out / f"error-vs-return-{a.bags.replace('/', '-')}.md"
    path.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
