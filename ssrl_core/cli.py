"""The ``ssrl`` command line: ``collect``, ``learn``, ``table``, ``evaluate``, ``inspect``, ``dataset``, ``repair``."""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
from pathlib import Path

from ssrl_core.bag import BagError
from ssrl_core.config import DEVICE_CHOICES as DEVICE_HELP
from ssrl_core.flags import SCALES, add_config_args, apply, overrides



def _cmd_collect(args: argparse.Namespace) -> int:
    from ssrl_core.collect import collect
    from ssrl_core.config import CollectConfig

    changes = overrides(args, CollectConfig)
    families = changes.pop("family", "cheetah-vel").split(",")
    cfgs = [apply(CollectConfig.for_scale(args.scale, family), changes).validate() for family in families]
    only = tuple(int(x) for x in args.tasks.split(",")) if args.tasks else None
    records = collect(cfgs, args.out, jobs=args.jobs, only=only, checkpoint_every=args.checkpoint_every)
    print(json.dumps(records, indent=2))
    return 0


def _cmd_learn(args: argparse.Namespace) -> int:
    from ssrl_core.bag import folder_family
    from ssrl_core.config import LearnConfig, default_run_dir
    from ssrl_core.continual import ContinualLearner

    cfg = apply(LearnConfig.for_scale(args.scale, folder_family(args.bags)), overrides(args, LearnConfig)).validate()
    out = args.out or default_run_dir(args.bags, cfg.method, args.scale, cfg.seed)
    results = ContinualLearner(args.bags, out, cfg, device=args.device).run()
    if results.get("stopped"):
        return 1
    bwt = "–" if results["BWT"] is None else f"{results['BWT']:.1f}"
    print(f"{cfg.method} on {results['family']}: PER {results['PER']:.1f}, BWT {bwt}; results in {out}")
    return 0


def row_labels(text: str) -> list[str]:
    """``--rows``: labels separated by ``|`` or by a comma with no space after it, so a label's own ", " stays
    (``SS-RL,Finetune``; ``SS-RL, buffer 200|SS-RL, buffer 300``)."""
    return [r.strip() for r in re.split(r"\||,(?!\s)", text) if r.strip()]


def _cmd_table(args: argparse.Namespace) -> int:
    import time

    from ssrl_core.tables import (against_rows, deadline_at, existing_results, floor_means, grid, run_grid, seed_floors,
                                  task_floor_rows, trial_summary, write_table)

    seeds = [int(x) for x in args.seeds.split(",")]
    overrides = ({"steps": args.steps} if args.steps else {}) | (
        {"teacher_steps": args.teacher_steps} if args.teacher_steps else {})
    if args.teacher_alpha is not None:  # other teachers: their trials have other keys, their tables another name
        from dataclasses import replace

        from ssrl_core.bag import folder_family
        from ssrl_core.config import LearnConfig

        teacher = LearnConfig.for_scale(args.scale, folder_family(args.bags)).teacher
        overrides["teacher"] = replace(teacher, alpha=args.teacher_alpha)
    tables = args.table.split(",")
    grids = {t: grid(t, args.bags, args.scale, seeds, **overrides) for t in tables}
    if args.rows:
        wanted = row_labels(args.rows)
        known = {trial.label for trials in grids.values() for trial in trials}
        if set(wanted) - known:
            raise ValueError(f"unknown rows {sorted(set(wanted) - known)}; the tables have {sorted(known)}")
        grids = {t: [trial for trial in trials if trial.label in wanted] for t, trials in grids.items()}
        grids = {t: trials for t, trials in grids.items() if trials}
    everything = list({trial.key: trial for trials in grids.values() for trial in trials}.values())
    start = time.time()
    deadline = deadline_at(args.deadline) if args.deadline else None
    if args.existing:
        done, found_results = existing_results(everything, args.results)
    else:  # every trial's results, but those a --deadline left unstarted
        ran = {r["key"]: r for r in run_grid(everything, args.cache, args.address or None, args.num_cpus, args.results,
                                             args.device, deadline)}
        done = [t for t in everything if t.key in ran]
        found_results = [ran[t.key] for t in done]
    missing = sorted({f"{t.label} (seed {t.config['seed']})" for t in everything} -
                     {f"{t.label} (seed {t.config['seed']})" for t in done})
    if not done and deadline is not None and not args.existing:
        raise ValueError(f"--deadline {args.deadline}: no trial could end before it, and none has a result file in "
                         f"{args.results}")
    if not done:
        raise ValueError(f"no result file of these trials in {args.results}")
    if missing:
        print(f"not run yet: {', '.join(missing)}")
    results = dict(zip([t.key for t in done], found_results))
    grids = {t: [trial for trial in trials if trial.key in results] for t, trials in grids.items()}
    grids = {t: trials for t, trials in grids.items() if trials}
    seeds = sorted({t.config["seed"] for t in done})
    family, quality = Path(args.bags).resolve().parent.name, Path(args.bags).name
    c = everything[0].config
    per_seed_floors = seed_floors(args.bags, seeds, c["eval_episodes"], c["max_episode_steps"], args.cache)  # rolled out once
    floor_rows, floor_tasks = floor_means(per_seed_floors), task_floor_rows(per_seed_floors)
    against = {}
    for other in [t for t in args.against.split(",") if t]:  # their result files only: nothing is trained for them
        done, found_results = existing_results(grid(other, args.bags, args.scale, seeds, **overrides), args.results)
        if not done:
            raise ValueError(f"--against {other}: no result file of its trials in {args.results}")
        against[other] = against_rows(done, found_results)
    for table, trials in grids.items():
        found = [results[t.key] for t in trials]
        suffix = (f"-steps{args.steps}" if args.steps else "") + (
            f"-alpha{args.teacher_alpha:g}" if args.teacher_alpha is not None else "") + (
            f"-teachers{args.teacher_steps}" if args.teacher_steps else "")
        path = write_table(table, trials, found, args.out, f"{table}-{family}-{quality}-{args.scale}{suffix}", floor_rows,
                           {o: rows for o, rows in against.items() if o != table}, floor_tasks)
        print(path.read_text())
        print(json.dumps(trial_summary(trials, found), indent=2))
    print(f"wall time {time.time() - start:.0f} s; tables in {args.out}")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from ssrl_core.checkpoint import load_checkpoint
    from ssrl_core.evaluate import episode_returns, returns_table
    from ssrl_core.policy import MultiHeadPolicy
    from ssrl_core.tasks import TaskSequence

    ck = load_checkpoint(args.checkpoint)
    seq = TaskSequence.from_dict(ck["sequence"])
    policy = MultiHeadPolicy.from_checkpoint_state(ck["policy"])
    seed = args.seed if args.seed is not None else int(ck["config"]["seed"]) * 1000
    horizon = args.max_episode_steps or int(ck["config"]["max_episode_steps"])
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    out = {}
    for task in policy.tasks:
        returns = episode_returns(policy.numpy_head(task), seq.find(task), args.episodes, seed, horizon)
        out[seq.find(task).name] = {"returns": returns, "mean": sum(returns) / len(returns)}
    print(json.dumps(out, indent=2) if args.json else returns_table(out))
    return 0


def _cmd_inspect(args: argparse.Namespace) -> int:
    import numpy as np

    from ssrl_core.bag import read_transitions

    status = 0
    if args.markdown:
        print("| file | task | transitions | whole episodes: mean / max | uniform random | zero action | reference | "
              "threshold | medium at step | medium policy | warm-up |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for path in args.bags:
        try:
            arrays, info = read_transitions(path)
        except BagError as exc:
            print(f"error: {exc}", file=sys.stderr)
            status = 1
            continue
        n = len(arrays)
        returns = arrays.whole_episode_returns()
        rec = info.json("collection")
        if args.markdown:
            task = info.json("task", {})
            cells = [f"{rec[k]:.1f}" for k in ("random_return", "zero_return", "reference_return", "medium_threshold")] \
                if rec else ["–"] * 4
            medium = [f"{rec['medium_step']:,}", f"{rec['medium_policy_return']:.1f}"] if rec else ["–", "–"]
            warm = f"{rec['warmup_share_mr']:.1%}" if rec and info.dataset.get("quality") == "mr" else "–"
            print(f"| {path} | {info.dataset.get('family', '?')}-{task.get('index', '?')} | {n:,} | "
                  f"{len(returns)}: {np.mean(returns):.1f} / {np.max(returns):.1f} | {' | '.join(cells)} | "
                  f"{' | '.join(medium)} | {warm} |")
            continue
        print(f"{path}: {n} transitions, {len(np.unique(arrays.episode))} episodes, "
              f"{Path(path).stat().st_size / max(n, 1):.0f} B/transition")
        task = info.json("task", {})
        if task:
            params = {k: (round(v, 4) if isinstance(v, float) else "per-element multipliers") for k, v in task["params"].items()}
            print(f"  task: {info.dataset.get('family', '?')}-{task['index']} {params}, quality {info.dataset.get('quality', '?')}")
        print(f"  episode returns: {len(returns)} whole, mean {np.mean(returns):.1f}, max {np.max(returns):.1f}, "
              f"min {np.min(returns):.1f}")
        if rec:
            print(f"  returns: uniform random {rec['random_return']:.1f}, zero action {rec['zero_return']:.1f}, "
                  f"reference {rec['reference_return']:.1f} (best SAC evaluation of {rec['sac_steps']} steps)")
            print(f"  medium: threshold {rec['medium_threshold']:.1f}, first reached at step {rec['medium_step']} by the "
                  f"policy of return {rec['medium_policy_return']:.1f}")
            if info.dataset.get("quality") == "mr":
                print(f"  warm-up (uniform random): {rec['warmup_share_mr']:.1%} of the file")
            if rec["zero_return"] >= rec["medium_threshold"]:
                print("  note: standing still (zero action) already scores at or above the medium threshold")
    return status


def _cmd_dataset(args: argparse.Namespace) -> int:
    from ssrl_core.dataset import build_dataset

    report = build_dataset(args.recordings, args.out, args.quality, args.min_transitions, args.renumber)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"{args.out}: {report['family']}, {len(report['tasks'])} task(s) from {len(report['recordings'])} recording(s)")
    print("| task | recorded as | transitions | episodes | return mean | min | max |\n|---|---|---:|---:|---:|---:|---:|")
    for name, t in report["tasks"].items():
        print(f"| {name} | {t['recorded_as']} | {t['transitions']} | {t['episodes']} | {t['return_mean']:.1f} | "
              f"{t['return_min']:.1f} | {t['return_max']:.1f} |")
    return 0


def _cmd_repair(args: argparse.Namespace) -> int:
    from ssrl_core.repair import repair

    out, found = repair(args.file, args.out or None)
    arrays_note = f"{found.n_transitions} transitions, {found.n_messages} messages"
    print(f"{args.file}: {found.problem}; kept {arrays_note} of its complete chunks in {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ssrl``."""
    from ssrl_core.config import CollectConfig

    parser = argparse.ArgumentParser(prog="ssrl", description="Continual offline RL (SS-RL) for robots.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("collect", help="collect M-R and M datasets with online SAC, per task")
    p.add_argument("--scale", default="bench", choices=SCALES, help="budget preset (default: bench)")
    p.add_argument("--out", default="bags", help="output folder (default: bags)")
    p.add_argument("--jobs", type=int, default=2, help="tasks collected in parallel, one process each (default: 2)")
    p.add_argument("--tasks", default="", help="comma-separated task indices (default: all)")
    p.add_argument("--checkpoint-every", type=int, default=10,
                   help="save each task's SAC run every N evaluations, into <out>/.resume/, and resume a saved run "
                        "(0: never; default: 10)")
    add_config_args(p, CollectConfig)
    p.set_defaults(func=_cmd_collect)
    from ssrl_core.config import LearnConfig

    p = sub.add_parser("learn", help="run the continual offline learner (Algorithm 1) on a folder of task bags")
    p.add_argument("--bags", default="bags/cheetah-vel/mr", help="folder with task-<i>.mcap (default: bags/cheetah-vel/mr)")
    p.add_argument("--scale", default="bench", choices=SCALES, help="budget preset (default: bench)")
    p.add_argument("--out", default="", help="run directory (default: runs/<family>-<quality>-<method>-<scale>-seed<seed>)")
    p.add_argument("--device", default="auto", help=f"where to compute: {DEVICE_HELP} (default: auto)")
    add_config_args(p, LearnConfig)
    p.set_defaults(func=_cmd_learn)
    p = sub.add_parser("table", help="run a method grid on Ray and write one of the paper's tables (I-V) and Fig. 2")
    p.add_argument("--table", default="methods",
                   help="comma-separated: methods (Tables I/II), ablations (III), buffer (IV), lambda (V), "
                        "anchor (the variant ss-rl-anchored's trunk-anchor weight; not the paper's) (default: methods)")
    p.add_argument("--bags", default="bags/cheetah-vel/mr", help="folder with task-<i>.mcap, its name the quality (default: bags/cheetah-vel/mr)")
    p.add_argument("--scale", default="bench", choices=SCALES, help="budget preset of every trial (default: bench)")
    p.add_argument("--seeds", default="0", help="comma-separated seeds (default: 0)")
    p.add_argument("--steps", type=int, default=0, help="phase-1 updates per task (0: the scale's)")
    p.add_argument("--teacher-steps", type=int, default=0,
                   help="updates of every teacher; the table is named -teachers<N> (0: the scale's, per family)")
    p.add_argument("--teacher-alpha", type=float, default=None,
                   help="TD3+BC's α of every teacher; 0 is behaviour cloning; the table is named -alpha<A> "
                        "(default: the scale's, 2.5)")
    p.add_argument("--rows", default="", help="row labels to run, separated by ',' or '|' (a label's own ', ' is kept; default: every row), e.g. "
                   "'SS-RL,Finetune' or 'SS-RL, buffer 200|SS-RL, buffer 300'")
    p.add_argument("--address", default="", help="Ray cluster address (default: a local Ray instance)")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--device", default="auto", help=f"where each trial computes: {DEVICE_HELP}; a GPU trial asks Ray "
                   "for one GPU (default: auto, a GPU where the cluster has them)")
    p.add_argument("--cache", default="runs/cache", help="run directories and shared teachers; checkpoints stay here (default: runs/cache)")
    p.add_argument("--results", default="benchmarks/results/trials",
                   help="one small result file per finished trial, keyed by config and data content; tables are built from them "
                        "(default: benchmarks/results/trials)")
    p.add_argument("--out", default="tables", help="where the Markdown, CSV and PNG go (default: tables)")
    p.add_argument("--against", default="",
                   help="comma-separated tables whose result files (same bags, scale, seeds, teachers) every row is also "
                        "tested against, e.g. methods for a variant's ablation row (default: none)")
    p.add_argument("--existing", action="store_true",
                   help="train nothing: tables of the result files already in --results, naming the trials not run yet")
    p.add_argument("--deadline", default="",
                   help="HH:MM (UTC, its next occurrence): start no trial that, by the wall times of finished trials on "
                        "the same data (--results), would end after it; those not started are named, and the tables "
                        "hold the rest (default: none)")
    p.set_defaults(func=_cmd_table)
    p = sub.add_parser("evaluate", help="evaluate every head of a checkpoint in MuJoCo (in-process)")
    p.add_argument("--checkpoint", required=True, help="checkpoint file")
    p.add_argument("--episodes", type=int, default=5, help="episodes per head (default: 5)")
    p.add_argument("--seed", type=int, default=None, help="reset seed (default: the learner's evaluation seed)")
    p.add_argument("--max-episode-steps", type=int, default=None, help="horizon (default: the checkpoint's)")
    p.add_argument("--json", action="store_true", help="print JSON (task name -> returns) instead of a table")
    p.set_defaults(func=_cmd_evaluate)
    p = sub.add_parser("inspect", help="check dataset files and print their contents")
    p.add_argument("bags", nargs="+", help="MCAP files")
    p.add_argument("--markdown", action="store_true", help="one Markdown table row per file")
    p.set_defaults(func=_cmd_inspect)
    from ssrl_core.dataset import MIN_TRANSITIONS

    p = sub.add_parser("dataset", help="build a dataset folder (task-<i>.mcap) from recordings of the robot's loop")
    p.add_argument("recordings", nargs="+", help="recorder_node MCAP files (any tasks, switches and restarts)")
    p.add_argument("--out", required=True, help="the dataset folder to create (it must not hold a dataset yet)")
    p.add_argument("--quality", default="recorded", help="quality tag stored in the files (default: recorded)")
    p.add_argument("--min-transitions", type=int, default=MIN_TRANSITIONS,
                   help=f"fewest transitions of a task worth learning from (default: {MIN_TRANSITIONS})")
    p.add_argument("--renumber", action="store_true",
                   help="make the recorded tasks 0..k-1 of a new sequence, in the order they were met (default: keep "
                        "their indices, which must then be 0..k-1)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_cmd_dataset)
    p = sub.add_parser("repair", help="turn an unfinished (.part) or cut-off recording into a valid file of its complete "
                                      "chunks; the original is kept")
    p.add_argument("file", help="the damaged MCAP file")
    p.add_argument("--out", default="", help="output file (default: X.mcap for X.mcap.<writer>.part, else X.repaired.mcap)")
    p.set_defaults(func=_cmd_repair)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except (ValueError, BagError) as exc:
        print(f"ssrl {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
