"""Does a row fall short by what it learns or by what it forgets? Eq. 14's PER, split in two.

PER = mean_n a[N][n] (Eq. 14) = A − F, where

- A = mean_n a[n][n], each head's return right after its own task (what the row learned; the last
  head's is its final return), and
- F = (1/N) Σ_{n<N} (a[n][n] − a[N][n]) = (N − 1)/N · BWT, what the later tasks took from the old
  heads (Eq. 14's BWT terms, :func:`ssrl_core.metrics.head_losses`, summed over N tasks).

Multitask trains every head at once and is evaluated once: its A is its PER and it has no F. Beside
A stands A − T, T being the mean own-task return of the row's teachers μ_i (the ceiling of
distillation, as the tables give it). Reads the trial result files of ``--results`` for one set of
bags (every row found, or ``--rows``), and writes per row PER, A, A − T and F, each mean ± std over
seeds, with Welch's t (:func:`ssrl_core.tables.resolved`, at least 3 seeds a side) of A and of F
against ``--reference`` (SS-RL): an ordering only where |t| > 2. The tables' floors (zero action,
uniform random, the data's mean episode: :func:`ssrl_core.tables.floors`) close it; a floor learns
and forgets nothing, so its A is its PER.

    .venv/bin/python benchmarks/learned_forgotten.py --results benchmarks/results/machine-replicate-zen4 \\
        --bags cheetah-vel/m --seeds 0,1,2 --out benchmarks/results/machine-replicate-zen4
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ssrl_core.metrics import per_bwt
from ssrl_core.tables import MIN_SEEDS, floors, mean_std, t_cell, tested, trial_files


CEILING = "teachers μ_i on their own tasks (ceiling)"
"""The floor row of the teachers, as the tables name it: T of each distinct teacher set."""


def split(matrix: list[list[float | None]]) -> tuple[float, float, float | None]:
    """(PER, A, F) of one Eq. 14 matrix: F = (N − 1)/N · BWT and A = PER + F (the mean of a[n][n]). A matrix with only
    its last row (Multitask) has no BWT: A = PER, F None."""
    per, bwt = per_bwt(matrix)
    if bwt is None:
        return per, per, None
    forgot = bwt * (len(matrix) - 1) / len(matrix)
    return per, per + forgot, forgot


@dataclass
class Split:
    """What :func:`rows_of` found: per row label its seeds, PER, A, A − T and F per trial (F None for Multitask);
    T of each distinct teacher set; and the trials' (evaluation episodes, episode horizon), for the floors."""

    rows: dict[str, dict[str, list]] = field(default_factory=dict)
    ceiling: list[float] = field(default_factory=list)
    settings: tuple[int, int] | None = None

    def seeds(self) -> list[int]:
        """Every seed of any row, sorted (the floors are rolled out for these)."""
        return sorted({s for r in self.rows.values() for s in r["seed"]})


def rows_of(results: str | Path, bags: str, seeds: set[int] | None = None, labels: list[str] | None = None) -> Split:
    """:class:`Split` of the trial result files in ``results`` for the bags named (and the seeds and row labels, when
    given). They must share one protocol: evaluation, teachers and π's steps (else ValueError)."""
    found = Split()
    settings: set[tuple[int, int]] = set()
    protocol: set[str] = set()
    ceiling: dict[tuple[str, ...], float] = {}
    for path in trial_files(results):
        try:
            r = json.loads(path.read_text())
            cfg = r["config"]
            if r.get("bags") != bags or (seeds is not None and cfg["seed"] not in seeds) or (labels and r["label"] not in labels):
                continue
            per, learned, forgot = split(r["matrix"])
            teachers = float(np.mean([t["return"] for t in r["teachers"].values()]))
            teacher_set = tuple(sorted(t["key"] for t in r["teachers"].values()))
            run = (cfg["eval_episodes"], cfg["max_episode_steps"])
            how = json.dumps([cfg["teacher"], cfg["teacher_steps"], cfg["steps"], cfg["schedule"]], sort_keys=True)
        except (ValueError, KeyError, TypeError, IndexError) as e:
            raise ValueError(f"{path}: not a readable trial result file ({type(e).__name__}: {e})") from None
        settings.add(run)
        protocol.add(how)
        ceiling[teacher_set] = teachers
        row = found.rows.setdefault(r["label"], {"seed": [], "PER": [], "A": [], "A-T": [], "F": []})
        for k, v in (("seed", cfg["seed"]), ("PER", per), ("A", learned), ("A-T", learned - teachers), ("F", forgot)):
            row[k].append(v)
    if len(settings) > 1 or len(protocol) > 1:
        raise ValueError(f"{results}: the {bags} trials do not share one protocol (evaluation {sorted(settings)}; "
                         f"teachers and steps {sorted(protocol)}); keep one with --rows or --seeds")
    found.ceiling = list(ceiling.values())
    found.settings = settings.pop() if settings else None
    return found


def _t(a: list[float | None], b: list[float | None]) -> str:
    """The t cell of mean(a) − mean(b) (:func:`ssrl_core.tables.t_cell` of ``tested``), Multitask's missing F left out."""
    return t_cell(tested([v for v in a if v is not None], [v for v in b if v is not None]))


def report(found: Split, bags: str, reference: str, floor_rows: dict[str, list[float]], source: str) -> str:
    """The Markdown: one line per row (highest PER first), its t against the reference, then the floors."""
    ref = found.rows.get(reference)
    md = [f"# What each row learned and what it forgot: {bags} ({source})\n\n",
          "PER = A − F (Eq. 14). A = mean_n a[n][n], each head's return right after its own task; F = (1/N) Σ_{n<N} "
          "(a[n][n] − a[N][n]) = (N − 1)/N · BWT, what the later tasks took from the old heads; T = the row's teachers' "
          "mean own-task return (A − T > 0: the heads learned their tasks better than μ_i did). Multitask has one "
          "evaluation, so A = PER and no F. Mean ± std over seeds; t: Welch's t of the row minus "
          f"{reference}, in bold where |t| > 2 (only rows of at least {MIN_SEEDS} seeds are tested; a negative t on F: "
          "the row forgets less). Floors in italics: they neither learn nor forget, A = PER.\n\n",
          "| row | seeds | PER | A (learned) | A − T | F (forgotten) | t on A | t on F |\n",
          "|---|---|---:|---:|---:|---:|---:|---:|\n"]
    for label, r in sorted(found.rows.items(), key=lambda kv: -float(np.mean(kv[1]["PER"]))):
        tested = ref is not None and label != reference
        ta, tf = (_t(r["A"], ref["A"]), _t(r["F"], ref["F"])) if tested else ("", "")
        md.append(f"| {label} | {','.join(map(str, sorted(r['seed'])))} | {mean_std(r['PER'])} | {mean_std(r['A'])} | "
                  f"{mean_std(r['A-T'])} | {mean_std(r['F'])} | {ta} | {tf} |\n")
    for name, values in ({CEILING: found.ceiling} | floor_rows).items():
        md.append(f"| *{name}* | {len(values)} | {mean_std(values)} | {mean_std(values)} | | | | |\n")
    return "".join(md)


def main(argv: list[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--results", required=True, help="folder of trial result files (<key>.json), as ssrl table writes")
    p.add_argument("--bags", required=True, help="the data, as the result files name it: <family>/<quality>")
    p.add_argument("--seeds", default="", help="comma-separated seeds to keep (default: every seed found)")
    p.add_argument("--rows", default="", help="row labels to keep, separated by '|' (default: every row found)")
    p.add_argument("--reference", default="SS-RL", help="the row every other is tested against (default: SS-RL)")
    p.add_argument("--bags-root", default="bags", help="where <family>/<quality> lies, for the floors (default: bags)")
    p.add_argument("--cache", default="runs/cache", help="where the floors' rollouts are cached, as ssrl table's (default: runs/cache)")
    p.add_argument("--out", default="benchmarks/results", help="folder of the Markdown file (default: benchmarks/results)")
    p.add_argument("--name", default="", help="file stem (default: learned-forgotten-<family>-<quality>[-seeds<S>])")
    a = p.parse_args(argv)
    seeds = {int(s) for s in a.seeds.split(",") if s} or None
    try:
        found = rows_of(a.results, a.bags, seeds, [r for r in a.rows.split("|") if r] or None)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    if not found.rows:
        raise SystemExit(f"{a.results}: no trial result file of {a.bags}" + (f" at seeds {a.seeds}" if seeds else ""))
    episodes, horizon = found.settings  # set whenever a row is found
    floor_rows = floors(str(Path(a.bags_root) / a.bags), found.seeds(), episodes, horizon, a.cache)
    family, quality = a.bags.split("/")
    stem = a.name or f"learned-forgotten-{family}-{quality}" + (f"-seeds{''.join(map(str, sorted(seeds)))}" if seeds else "")
    out = Path(a.out) / f"{stem}.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(report(found, a.bags, a.reference, floor_rows, a.results))
    print(out)
    return out


if __name__ == "__main__":
    main()
