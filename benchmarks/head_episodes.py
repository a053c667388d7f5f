"""Each final head's return over episodes the learner never evaluated: how far a per-head gap is noise.

A trial scores head i by the mean of ``eval_episodes`` (5 at bench) episodes, reset seeds
``seed*1000 + k``; its row's a[N][i] (PER is their mean, Eq. 14). On ant-dir one episode's return
ranges over hundreds to thousands (a fall ends it early), so a per-head difference between two rows
can be the evaluation's noise. This loads each trial's final π (``runs/cache/<key>``) and rolls every
head out again over ``--episodes`` new episodes, reset seeds ``seed*1000 + --offset + k``, beside its
teacher μ_i on the same episodes, and reports per (row, seed, head) the mean, its standard error and
the falls; per (row, head) and per row (PER) the means over seeds, each row against the first by
Welch's t over seeds (only with 3 seeds a side; an ordering only where |t| > 2); for the first two
rows, seed by seed, Welch's t over the episodes; and the standard error that the learner's own
few episodes leave in each trial's PER. The learner's own evaluation is not changed:
this is a diagnostic beside it.

With ``--after-task K`` it rolls out π as it was at the end of task K instead (the run's
``task<K>-phase3.pt``), heads 0..K: a[K][i] over new episodes. ``--from-json`` given the final π's file
and those of K = 0..N-1 then adds BWT (Eq. 14) from the new episodes beside the learner's, per row and
split by old head (each a[n][n] − a[N][n]).

    .venv/bin/python benchmarks/head_episodes.py --rows "SS-RL|SS-RL+ (jittered replay; not the paper's)" \\
        --bags ant-dir/mr --results benchmarks/results/machine-replicate --name head-episodes-ant-dir-mr-amd
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

from ssrl_core.bag import load_task_folder
from ssrl_core.checkpoint import load_checkpoint
from ssrl_core.config import LearnConfig
from ssrl_core.evaluate import episode_records
from ssrl_core.metrics import head_losses, per_bwt
from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.tables import MIN_SEEDS, floor_means, mean_std, resolved, seed_floors, trial_files
from ssrl_core.tables import tested as welch  # resolved(a, b) where each side holds ``least`` values, else None
from ssrl_core.teachers import load_or_train


def summarise(records: list[tuple[float, int, bool]]) -> dict:
    """Mean return, its standard error, falls and the returns of one head's (or teacher's) episodes."""
    returns = [r for r, _, _ in records]
    se = float(np.std(returns, ddof=1) / math.sqrt(len(returns))) if len(returns) > 1 else None
    return {"mean": float(np.mean(returns)), "se": se, "falls": sum(f for _, _, f in records), "returns": returns}


def _floor_t(values: list[float], first: list[float]) -> float | None:
    """A floor against the first row, as the tables test it: the data's mean episode (one value) is a constant."""
    return welch(values, first) if len(values) != 1 else (resolved(values, first) if len(first) >= MIN_SEEDS else None)


def _t(t: float | None) -> str:
    return "–" if t is None else f"{t:+.2f}"


def _learner_se(r: dict) -> float:
    """The standard error of one head's return over the learner's ``eval_episodes``, from its new episodes' spread."""
    return float(np.std(r["head_returns"], ddof=1) / math.sqrt(r["eval_episodes"]))


def _per(out: list[dict], label: str, field: str) -> list[float]:
    """Per seed of ``label``, the mean over its heads of ``field`` (``head_mean``: PER over the new episodes)."""
    seeds = sorted({r["seed"] for r in out if r["label"] == label})
    return [float(np.mean([r[field] for r in out if r["label"] == label and r["seed"] == s])) for s in seeds]


def render(out: list[dict], rows: list[str], episodes: int, floors: dict[str, list[float]] | None = None) -> str:
    """Markdown: a line per (row, seed, head); per head and per row the means over seeds, each row tested against the
    first, beside the teachers' ceiling on the new episodes and ``floors`` (:func:`ssrl_core.tables.floor_means`, per
    seed, over the learner's episodes); the first two rows seed by seed; per trial PER and the standard error its
    evaluation leaves."""
    rows = [label for label in rows if any(r["label"] == label for r in out)]
    after = sorted({r["after_task"] for r in out if r.get("after_task") is not None})
    md = [f"π as it was at the end of task {', '.join(map(str, after))}, not the final π: the learner's returns are "
          "a[K][i], and a row's PER below is their mean over heads 0..K, not Eq. 14's final row.\n\n"] if after else []
    md += [f"| row | seed | head | learner's return (its {out[0]['eval_episodes'] if out else '?'} episodes) | "
          f"return over {episodes} new episodes ± s.e. | falls | μ_i on them ± s.e. | μ_i's falls |\n",
          "|---|---:|---:|---:|---:|---:|---:|---:|\n"]
    md += [f"| {r['label']} | {r['seed']} | {r['head']} | {r['learner_return']:.1f} | {r['head_mean']:.1f} ± {r['head_se']:.1f} | "
           f"{r['head_falls']} | {r['teacher_mean']:.1f} ± {r['teacher_se']:.1f} | {r['teacher_falls']} |\n" for r in out]
    if not rows:
        return "".join(md)
    others = rows[1:]
    md.append(f"\nPer head, means over seeds of the {episodes}-episode returns (the learner's means in brackets)"
              + (f"; t: Welch's t over seeds (at least 3 seeds a side), the row named minus {rows[0]}" if others else "") + ".\n\n")
    md.append("| head | " + " | ".join(rows) + "".join(f" | t, {o}" for o in others) + " |\n")
    md.append("|---:|" + "---:|" * (len(rows) + len(others)) + "\n")
    for h in sorted({r["head"] for r in out}):
        means = {label: [r["head_mean"] for r in out if r["label"] == label and r["head"] == h] for label in rows}
        learner = {label: [r["learner_return"] for r in out if r["label"] == label and r["head"] == h] for label in rows}
        cells = ["–" if not means[label] else f"{np.mean(means[label]):.1f} ({np.mean(learner[label]):.1f}), "
                 f"{len(means[label])} seeds" for label in rows]
        md.append(f"| {h} | " + " | ".join(cells) + "".join(f" | {_t(welch(means[o], means[rows[0]]))}" for o in others)
                  + " |\n")
    md.append(f"\nPer row, PER over seeds (mean ± std) from the learner's episodes and from the {episodes} new ones"
              + (f"; t: Welch's t over seeds (at least 3 seeds a side), the row minus {rows[0]}" if others else "") + ".\n\n"
              "| row | seeds | PER, learner | PER, new episodes | t, learner | t, new episodes |\n|---|---:|---:|---:|---:|---:|\n")
    first_new, first_old = _per(out, rows[0], "head_mean"), _per(out, rows[0], "learner_return")
    for label in rows:
        new, old = _per(out, label, "head_mean"), _per(out, label, "learner_return")
        first = label == rows[0]
        md.append(f"| {label} | {len(new)} | {mean_std(old)} | {mean_std(new)} | "
                  f"{'' if first else _t(welch(old, first_old))} | {'' if first else _t(welch(new, first_new))} |\n")
    ceiling = [float(np.mean([next(r["teacher_mean"] for r in out if r["seed"] == s and r["head"] == h)
                              for h in sorted({r["head"] for r in out if r["seed"] == s})]))
               for s in sorted({r["seed"] for r in out})]
    md.append(f"| *teachers μ_i on the new episodes (ceiling)* | {len(ceiling)} | | {mean_std(ceiling)} | | "
              f"{_t(welch(ceiling, first_new))} |\n")
    for name, values in (floors or {}).items():
        md.append(f"| *{name} (the learner's episodes)* | {len(values)} | {mean_std(values)} | | "
                  f"{_t(_floor_t(values, first_old))} | |\n")
    paired = sorted({(r["seed"], r["head"]) for r in out if r["label"] == rows[0]}
                    & {(r["seed"], r["head"]) for r in out if r["label"] == rows[1]}) if others else []
    if paired:
        md.append(f"\nSeed by seed, on the same {episodes} episodes: Welch's t over episodes, {rows[1]} minus {rows[0]} "
                  "(the trained policies of that seed held fixed).\n\n| seed | head | difference | t |\n|---:|---:|---:|---:|\n")
        for seed, h in paired:
            b, a = ([r for r in out if r["label"] == label and r["seed"] == seed and r["head"] == h][0]["head_returns"]
                    for label in rows[:2])
            md.append(f"| {seed} | {h} | {np.mean(a) - np.mean(b):+.1f} | {_t(welch(a, b, least=2))} |\n")
    runs = sorted({(r["label"], r["seed"]) for r in out}, key=lambda k: (rows.index(k[0]), k[1]))
    if runs:
        md.append(f"\nPer trial, PER (Eq. 14: the mean of its heads' final returns) from the learner's episodes and from the "
                  f"{episodes} new ones (± s.e.), and the standard error that the learner's {out[0]['eval_episodes']} episodes "
                  "leave in it (from the new episodes' spread).\n\n| row | seed | PER, learner | PER, new episodes | "
                  "s.e. of the learner's PER |\n|---|---:|---:|---:|---:|\n")
        for label, seed in runs:
            rs = [r for r in out if r["label"] == label and r["seed"] == seed]
            n = len(rs)
            se_new = math.sqrt(sum(r["head_se"] ** 2 for r in rs)) / n
            se_learner = math.sqrt(sum(_learner_se(r) ** 2 for r in rs)) / n
            md.append(f"| {label} | {seed} | {np.mean([r['learner_return'] for r in rs]):.1f} | "
                      f"{np.mean([r['head_mean'] for r in rs]):.1f} ± {se_new:.1f} | {se_learner:.1f} |\n")
    ses5 = [_learner_se(r) for r in out]
    if ses5:
        md.append(f"\nThe standard error of one head's {out[0]['eval_episodes']}-episode return, from the spread of its "
                  f"{episodes} new episodes: median {np.median(ses5):.1f}, range {min(ses5):.1f}-{max(ses5):.1f}.\n")
    return "".join(md)


def trial_matrices(out: list[dict], field: str) -> dict[tuple[str, int], list[list[float | None]]]:
    """Per (row, seed), a[K][i] (Eq. 14) from the lines of the final π (``after_task`` None: row N) and of π after
    tasks K < N (``--after-task K``); ``field`` ``head_mean`` reads the new episodes, ``learner_return`` the learner's.
    Entries no line gives are None."""
    matrices: dict[tuple[str, int], list[list[float | None]]] = {}
    for label, seed in {(r["label"], r["seed"]) for r in out}:
        lines = [r for r in out if r["label"] == label and r["seed"] == seed]
        n = max(r["head"] for r in lines) + 1
        m: list[list[float | None]] = [[None] * n for _ in range(n)]
        for r in lines:
            m[n - 1 if r.get("after_task") is None else r["after_task"]][r["head"]] = r[field]
        matrices[(label, seed)] = m
    return matrices


def render_bwt(out: list[dict], rows: list[str], episodes: int) -> str:
    """Markdown: per trial and per row (mean ± std over seeds, Welch's t against the first row), BWT (Eq. 14) from
    the learner's episodes and from the new ones, where the lines hold a[n][n] of every n < N (π after each task)."""
    new, old = trial_matrices(out, "head_mean"), trial_matrices(out, "learner_return")
    final = {(r["label"], r["seed"]) for r in out if r.get("after_task") is None}
    bwt: dict[str, list[tuple[int, float, float]]] = {}
    for (label, seed), m in sorted(new.items()):
        if (label, seed) in final and all(v is not None for v in m[-1]):
            b_new, b_old = per_bwt(m)[1], per_bwt(old[(label, seed)])[1]
            if b_new is not None and b_old is not None:
                bwt.setdefault(label, []).append((seed, b_old, b_new))
    rows = [label for label in rows if label in bwt]
    if not rows:
        return ""
    md = [f"\nBWT (Eq. 14: the mean over n < N of a[n][n] − a[N][n]; lower is less forgetting) from the learner's "
          f"episodes and from the {episodes} new ones (π after each task rolled out again); t: Welch's t over seeds "
          f"(at least 3 seeds a side), the row minus {rows[0]}. A row without π after each task (Multitask) has none.\n\n"
          "| row | seeds | BWT, learner | BWT, new episodes | t, learner | t, new episodes | per seed (learner → new) |\n"
          "|---|---:|---:|---:|---:|---:|---|\n"]
    first_old, first_new = [b for _, b, _ in bwt[rows[0]]], [b for _, _, b in bwt[rows[0]]]
    for label in rows:
        o, n = [b for _, b, _ in bwt[label]], [b for _, _, b in bwt[label]]
        first = label == rows[0]
        md.append(f"| {label} | {len(n)} | {mean_std(o)} | {mean_std(n)} | {'' if first else _t(welch(o, first_old))} | "
                  f"{'' if first else _t(welch(n, first_new))} | "
                  + ", ".join(f"{s}: {b:.1f} → {c:.1f}" for s, b, c in bwt[label]) + " |\n")
    return "".join(md) + render_head_losses(new, old, rows, bwt)


def render_head_losses(new: dict, old: dict, rows: list[str], bwt: dict[str, list[tuple[int, float, float]]]) -> str:
    """Markdown: BWT split by old head, per row (means over seeds, new episodes with the learner's in brackets; Welch's
    t of the new episodes against the first row) and per trial (learner → new): which heads a row's forgetting is."""
    seeds = {label: [s for s, _, _ in bwt[label]] for label in rows}
    loss_new = {label: [head_losses(new[(label, s)]) for s in seeds[label]] for label in rows}
    loss_old = {label: [head_losses(old[(label, s)]) for s in seeds[label]] for label in rows}
    heads = min(len(v[0]) for v in loss_new.values())
    md = [f"\nBWT by old head: a[n][n] − a[N][n], means over seeds from the new episodes (the learner's in brackets); "
          f"t: Welch's t over seeds (at least 3 seeds a side) of the new episodes' losses, the row minus {rows[0]}.\n\n"
          "| row | " + " | ".join(f"lost {n}" for n in range(heads)) + " | "
          + " | ".join(f"t, lost {n}" for n in range(heads)) + " |\n"
          "|---|" + "---:|" * (2 * heads) + "\n"]
    for label in rows:
        cells = [f"{np.mean([v[n] for v in loss_new[label]]):.1f} ({np.mean([v[n] for v in loss_old[label]]):.1f})"
                 for n in range(heads)]
        ts = ["" if label == rows[0] else _t(welch([v[n] for v in loss_new[label]], [v[n] for v in loss_new[rows[0]]]))
              for n in range(heads)]
        md.append(f"| {label} | " + " | ".join(cells) + " | " + " | ".join(ts) + " |\n")
    md.append("\nPer trial, each old head's loss, the learner's episodes → the new ones.\n\n"
              "| row | seed | " + " | ".join(f"lost {n}" for n in range(heads)) + " |\n|---|---:|" + "---:|" * heads + "\n")
    for label in rows:
        for s, lo, ln in zip(seeds[label], loss_old[label], loss_new[label]):
            md.append(f"| {label} | {s} | " + " | ".join(f"{lo[n]:.1f} → {ln[n]:.1f}" for n in range(heads)) + " |\n")
    return "".join(md)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", default="SS-RL|SS-RL+ (jittered replay; not the paper's)",
                    help="row labels, |-separated; each is tested against the first, and the first two seed by seed (default: %(default)s)")
    ap.add_argument("--bags", default="ant-dir/mr", help="the data folder of the trials, <family>/<quality> (default: %(default)s)")
    ap.add_argument("--results", default="benchmarks/results/trials", help="trial result files (default: %(default)s)")
    ap.add_argument("--cache", default="runs/cache", help="run directories and teachers (default: %(default)s)")
    ap.add_argument("--seeds", default="", help="roll out only the trials of these seeds, comma-separated, so that a "
                                                 "seed added later joins the others through --from-json (default: all)")
    ap.add_argument("--episodes", type=int, default=20, help="new episodes per head (default: %(default)s)")
    ap.add_argument("--offset", type=int, default=100,
                    help="episode k resets with seed*1000 + offset + k; the learner's are offset 0 (default: %(default)s)")
    ap.add_argument("--out", default="benchmarks/results", help="where the Markdown and JSON go (default: %(default)s)")
    ap.add_argument("--name", default="", help="file name stem (default: head-episodes-<family>-<quality>)")
    ap.add_argument("--after-task", type=int, default=None,
                    help="roll out π as it was at the end of task K (the run's task<K>-phase3.pt) and its heads 0..K, "
                         "beside the learner's a[K][i]: whether a head's return right after its own task (the a[i][i] "
                         "of BWT, Eq. 14) is the policy or its few episodes (default: the final π)")
    ap.add_argument("--from-json", default="",
                    help="rewrite the report from these runs' JSON files (comma-separated; rows as --rows), rolling nothing "
                         "out; to --out/--name, or beside the first file without --name. Given the final π's file and "
                         "--after-task files, it reports on the final π and adds BWT from the new episodes")
    args = ap.parse_args()
    rows = [r.strip() for r in args.rows.split("|")]
    records = [json.loads(p.read_text()) for p in trial_files(args.results)]
    records = [r for r in records if r["label"] in rows and r["bags"] == args.bags]
    if args.seeds:
        try:
            seeds = {int(x) for x in args.seeds.split(",")}
        except ValueError:
            ap.error(f"--seeds {args.seeds!r}: not a comma-separated list of integers")
        records = [r for r in records if r["config"]["seed"] in seeds]
    bags = str(Path("bags") / args.bags)

    def floors_of(out: list[dict]) -> dict[str, list[float]] | None:
        """The tables' floors of the seeds in ``out`` (cached in ``--cache``), from the trials' evaluation settings,
        over the tasks of the heads in ``out`` (all of them for the final π; 0..K with ``--after-task K``)."""
        if not out or not records:
            return None
        cfg = LearnConfig.from_dict(records[0]["config"])
        per_seed = seed_floors(bags, sorted({r["seed"] for r in out}), cfg.eval_episodes, cfg.max_episode_steps, args.cache)
        return floor_means([tasks[:max(r["head"] for r in out) + 1] for tasks in per_seed])

    if args.from_json:
        files = [Path(f) for f in args.from_json.split(",")]
        out = [line for f in files for line in json.loads(f.read_text()) if line["label"] in rows]
        if len({line["episodes"] for line in out}) > 1 or len({(line["seed"], line["first_reset_seed"]) for line in out}) \
                > len({line["seed"] for line in out}):
            ap.error(f"{args.from_json}: the files roll out different episodes; their heads do not compare")
        target = Path(args.out) / f"{args.name}.md" if args.name else files[0].with_suffix(".md")
        final = [line for line in out if line.get("after_task") is None]
        episodes = out[0]["episodes"] if out else 0
        target.write_text(render(final or out, rows, episodes, floors_of(final or out))
                          + (render_bwt(out, rows, episodes) if final and len(final) < len(out) else ""))
        print(target)
        return
    if args.episodes < 2:
        ap.error("--episodes must be at least 2: a standard error needs two episodes")
    if args.offset < 1:
        ap.error("--offset must be at least 1: offset 0 replays the learner's own evaluation episodes")
    torch.set_num_threads(1)
    seq, data = load_task_folder(bags)
    teachers: dict[str, dict] = {}  # a teacher is shared by every row of its seed
    out = []
    for rec in sorted(records, key=lambda r: (rows.index(r["label"]), r["config"]["seed"])):
        last = len(rec["matrix"]) - 1 if args.after_task is None else args.after_task
        ckpt = "latest.pt" if args.after_task is None else f"task{last}-phase3.pt"
        run = Path(args.cache) / rec["key"] / "checkpoints" / ckpt
        if last >= len(rec["matrix"]) or not run.exists():
            print(f"{rec['label']} seed {rec['config']['seed']}: no {run} (or no task {last}); skipped", flush=True)
            continue
        cfg = LearnConfig.from_dict(rec["config"])
        policy = MultiHeadPolicy.from_checkpoint_state(load_checkpoint(run)["policy"])
        start = cfg.seed * 1000 + args.offset
        for i in range(last + 1):
            teacher = load_or_train(Path(args.cache) / "teachers", data[i], seq[i], cfg)
            assert teacher is not None
            key = teacher.info["key"]
            if key not in teachers:
                teachers[key] = summarise(episode_records(teacher.act_raw, seq[i], args.episodes, start, cfg.max_episode_steps))
            head = summarise(episode_records(policy.numpy_head(i), seq[i], args.episodes, start, cfg.max_episode_steps))
            t = teachers[key]
            out.append({"label": rec["label"], "seed": cfg.seed, "head": i, "learner_return": rec["matrix"][last][i],
                        "eval_episodes": cfg.eval_episodes, "head_mean": head["mean"], "head_se": head["se"],
                        "head_falls": head["falls"],
                        "head_returns": head["returns"], "teacher_mean": t["mean"], "teacher_se": t["se"],
                        "teacher_falls": t["falls"], "episodes": args.episodes, "first_reset_seed": start,
                        "after_task": args.after_task})
            print(f"{rec['label']} seed {cfg.seed} head {i}: {head['mean']:.1f} ± {head['se']:.1f} "
                  f"(learner {rec['matrix'][last][i]:.1f}; μ_{i} {t['mean']:.1f})", flush=True)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    name = args.name or f"head-episodes-{args.bags.replace('/', '-')}"
    (Path(args.out) / f"{name}.json").write_text(json.dumps(out, indent=1) + "\n")
    report = render(out, rows, args.episodes, floors_of(out))
    (Path(args.out) / f"{name}.md").write_text(report)
    print(report)


if __name__ == "__main__":
    main()
