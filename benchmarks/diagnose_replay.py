"""Why one replay row beats another: what the final policy keeps of each old task, on the buffer and off it.

For every finished trial of the given rows (their result files and run directories in
``runs/cache/<key>``), this loads the final π, the shared teachers μ_j and the data D_j,
and reports per old task j (j < last task):

* ``mse_buffer``: mean squared error of head j against μ_j on the states of B_j (what Eq. 13 trains);
* ``mse_data``: the same over all states of D_j (what the task's evaluation visits, roughly);
* ``coverage``: mean distance (normalised states) from a D_j state to its nearest B_j state;
  rows that keep no buffer (EWC, Multitask, ...) show ``mse_buffer`` and ``coverage`` as none;
* ``path_to_data_states``, ``path_to_model_states``: for a buffer that holds states of no
  dataset (``ss-rl-ownpath``'s model rollouts), the mean distance (normalised states) from a
  state of head j's own path to its nearest B_j state of D_j, and to its nearest other B_j state:
  whether the model's states lie nearer where the head goes than the data's;
* ``mse_teacher_path``, ``mse_own_path``: the same error over the states μ_j visits in its
  evaluation episodes, and over those head j visits in its own (below): where the return is
  earned, and where a head that leaves μ_j's path ends up;
* ``mse_data_by_task``: head j's error on D_j at the end of task j, j + 1, ... (the run's
  ``task<k>-phase3.pt`` checkpoints): when the off-buffer error grows;
* ``own_path_by_task`` (with ``--paths-by-task``): head j of π at the end of task j, j + 1, ... rolled out
  again, its return and its error against μ_j on its own path; beside ``mse_data_by_task``, whether the head
  already leaves μ_j's path when its own task ends (distillation) or only later (forgetting);
* ``trunk_drift``, ``head_drift``: how far the shared trunk and head j have moved from the end of task j
  to the end, ||θ − θ_j|| / ||θ_j|| over their weights and biases (``task<j>-phase3.pt``): whether the
  trunk or the head carries the change;
* ``zero_action``, ``uniform_random``: the floors of task j over the same evaluation episodes
  (:func:`ssrl_core.evaluate.task_floors`), beside the head's final return;
* ``falls``, ``mean_steps``: head j rolled out again over the learner's evaluation episodes
  (:func:`ssrl_core.evaluate.episode_records`, reset seeds ``seed*1000 + k``): how many episodes
  the environment ended early (the robot fell: no more survival reward) and their mean length;
  ``replayed_return`` is those episodes' mean return, equal to ``final_return`` when run on the
  CPU the trial ran on; ``teacher_falls``, ``teacher_steps`` and ``teacher_return`` are the same
  for μ_j on the same episodes.

The report ends with each row's means per old head over its seeds (final return beside μ_j's and zero
action's). ``--rerender`` rewrites a report's Markdown from its JSON alone, running nothing.

    .venv/bin/python benchmarks/diagnose_replay.py --rows "SS-RL|Vanilla ER" --out benchmarks/results
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ssrl_core.bag import load_task_folder
from ssrl_core.checkpoint import load_checkpoint
from ssrl_core.config import LearnConfig
from ssrl_core.evaluate import episode_records, task_floors
from ssrl_core.policy import MultiHeadPolicy, relative_drift
from ssrl_core.selection import nearest_distance
from ssrl_core.tables import trial_files
from ssrl_core.teachers import load_or_train


def path_distances(path: np.ndarray, buffer: np.ndarray | None, data: np.ndarray) -> dict[str, float | None]:
    """``path_to_data_states`` and ``path_to_model_states`` (module docstring); none unless B_j holds both kinds."""
    none = {"path_to_data_states": None, "path_to_model_states": None}
    if buffer is None:
        return none
    rows = {r.tobytes() for r in data.astype(np.float32)}
    in_data = np.array([r.tobytes() in rows for r in buffer.astype(np.float32)])
    if in_data.all() or not in_data.any():
        return none
    return {"path_to_data_states": nearest_distance(path, buffer[in_data]),
            "path_to_model_states": nearest_distance(path, buffer[~in_data])}


def rollout(act, task, cfg: LearnConfig) -> tuple[float, float, int, np.ndarray]:
    """Mean return, mean length, falls and the visited states over the learner's evaluation episodes
    (:func:`episode_records`)."""
    visited: list[np.ndarray] = []

    def recording(obs: np.ndarray) -> np.ndarray:
        visited.append(np.array(obs, dtype=np.float32))
        return act(obs)

    records = episode_records(recording, task, cfg.eval_episodes, cfg.seed * 1000, cfg.max_episode_steps)
    return (float(np.mean([r for r, _, _ in records])), float(np.mean([n for _, n, _ in records])),
            sum(fell for _, _, fell in records), np.stack(visited))


def _num(value: float | None, digits: int) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _by_task_end(values: dict | None) -> list[tuple[int, Any]]:
    """A ``*_by_task`` field's (task end, value) pairs in task order (JSON keys are strings: 10 after 2)."""
    return sorted((int(k), v) for k, v in (values or {}).items())


def _mean(rs: list[dict], field: str) -> float | None:
    values = [r[field] for r in rs if r.get(field) is not None]
    return float(np.mean(values)) if values else None


def per_step(rs: list[dict], ret: str, steps: str) -> float:
    """Return per step pooled over the episodes of ``rs`` (each line holds equally many episodes)."""
    return sum(r[ret] for r in rs) / sum(r[steps] for r in rs)


def per_task_summary(by_label: dict[str, list[dict]]) -> list[str]:
    """Per row and old head j, means over the row's seeds: the head's final return a[N][j] (Eq. 14's PER
    term) beside μ_j's replayed return and zero action's on the same episodes, and the errors and drift that
    Eq. 13's replay term acts on. Whether a head ends above its teacher, or above standing still, is read here."""
    md = ["\n| row | old task | seeds | final return | μ_j's return | *zero action* | MSE on B_j | MSE on D_j | "
          "MSE on μ_j's path | MSE on own path | D_j → B_j distance | trunk moved since task j |\n"
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"]
    for label, rs in by_label.items():
        for j in sorted({r["task"] for r in rs}):
            t = [r for r in rs if r["task"] == j]
            md.append(f"| {label} | {j} | {len(t)} | {_mean(t, 'final_return'):.1f} | {_mean(t, 'teacher_return'):.1f} | "
                      f"*{_mean(t, 'zero_action'):.1f}* | {_num(_mean(t, 'mse_buffer'), 4)} | {_mean(t, 'mse_data'):.4f} | "
                      f"{_num(_mean(t, 'mse_teacher_path'), 4)} | {_num(_mean(t, 'mse_own_path'), 4)} | "
                      f"{_num(_mean(t, 'coverage'), 2)} | {_num(_mean(t, 'trunk_drift'), 3)} |\n")
    return md


def render(out: list[dict], rows: list[str]) -> str:
    """The Markdown report: a line per (row, seed, old task), then each row's means and falls, then each row's
    means per old task (:func:`per_task_summary`).

    ``return per step`` is the replayed episodes' return over their steps (zero action earns about
    1 per step on ant-dir, its survival reward): below it, a head loses return while upright."""
    md = ["| row | seed | old task | final return | replayed return | falls (head, μ_j) | mean steps (head, μ_j) | return per step (head, μ_j) | *zero action* | "
          "*uniform random* | MSE on B_j | MSE on D_j | MSE on D_j after task j, j+1, … | MSE on μ_j's path | MSE on own path | "
          "D_j → B_j distance | buffer states | trunk, head j moved since task j |\n",
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|\n"]
    md += [f"| {r['label']} | {r['seed']} | {r['task']} | {r['final_return']:.1f} | {r['replayed_return']:.1f} | "
           f"{r['falls']}, {r['teacher_falls']} of {r['episodes']} | {r['mean_steps']:.0f}, {r['teacher_steps']:.0f} | "
           f"{r['replayed_return'] / r['mean_steps']:.2f}, {r['teacher_return'] / r['teacher_steps']:.2f} | "
           f"*{r['zero_action']:.1f}* | "
           f"*{r['uniform_random']:.1f}* | {_num(r['mse_buffer'], 4)} | {r['mse_data']:.4f} | "
           f"{', '.join(f'{v:.3f}' for _, v in _by_task_end(r.get('mse_data_by_task'))) or '–'} | "
           f"{_num(r.get('mse_teacher_path'), 4)} | {_num(r.get('mse_own_path'), 4)} | "
           f"{_num(r['coverage'], 2)} | {r['buffer_states']} | "
           f"{_num(r.get('trunk_drift'), 3)}, {_num(r.get('head_drift'), 3)} |\n" for r in out]
    summary = ["\n| row | mean MSE on B_j | mean MSE on D_j | mean MSE on μ_j's path | mean MSE on own path | "
               "mean D_j → B_j distance | old heads' falls | μ_j's falls | "
               "return per step (heads, μ_j) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n"]
    by_label = {label: [r for r in out if r["label"] == label] for label in rows}
    for label, rs in by_label.items():
        if rs:
            n = sum(r["episodes"] for r in rs)
            summary.append(f"| {label} | {_num(_mean(rs, 'mse_buffer'), 4)} | {_num(_mean(rs, 'mse_data'), 4)} | "
                           f"{_num(_mean(rs, 'mse_teacher_path'), 4)} | {_num(_mean(rs, 'mse_own_path'), 4)} | "
                           f"{_num(_mean(rs, 'coverage'), 2)} | "
                           f"{sum(r['falls'] for r in rs)} of {n} | {sum(r['teacher_falls'] for r in rs)} of {n} | "
                           f"{per_step(rs, 'replayed_return', 'mean_steps'):.2f}, "
                           f"{per_step(rs, 'teacher_return', 'teacher_steps'):.2f} |\n")
    summary += per_task_summary(by_label)
    split = {label: rs for label, rs in by_label.items() if any(r.get("path_to_model_states") is not None for r in rs)}
    if split:
        summary.append("\n| row | mean distance, own path → B_j's dataset states | mean distance, own path → B_j's other "
                       "(model) states |\n|---|---:|---:|\n")
        summary += [f"| {label} | {_num(_mean(rs, 'path_to_data_states'), 3)} | "
                    f"{_num(_mean(rs, 'path_to_model_states'), 3)} |\n" for label, rs in split.items()]
    by_task = [r for r in out if r.get("own_path_by_task")]
    if by_task:
        summary.append("\n| row | seed | old task | return after task j, j+1, … | MSE on own path after task j, j+1, … | "
                       "MSE on D_j after task j, j+1, … | own path ÷ D_j at task j's end |\n|---|---:|---:|---|---|---|---:|\n")
        for r in by_task:
            paths = _by_task_end(r["own_path_by_task"])
            data = _by_task_end(r["mse_data_by_task"])
            summary.append(f"| {r['label']} | {r['seed']} | {r['task']} | {', '.join(f'{v[0]:.1f}' for _, v in paths)} | "
                           f"{', '.join(f'{v[1]:.4f}' for _, v in paths)} | {', '.join(f'{v:.4f}' for _, v in data)} | "
                           f"{paths[0][1][1] / data[0][1]:.1f} |\n")
    return "".join(md + summary)


def rerender(out: list[dict], rows: list[str] | None) -> str:
    """:func:`render` of a saved report; without ``rows``, its rows in the order they first appear in it."""
    return render(out, rows if rows is not None else list(dict.fromkeys(r["label"] for r in out)))


def in_row_order(records: list[dict], rows: list[str]) -> list[dict]:
    """Trial records in ``--rows`` order, then by seed: the saved report lists its lines so, and :func:`rerender`
    without ``rows`` (the order in which labels first appear) gives back the Markdown the run wrote."""
    return sorted(records, key=lambda r: (rows.index(r["label"]), r["config"]["seed"]))


DEFAULT_ROWS = "SS-RL|Vanilla ER"
"""The rows a run diagnoses when ``--rows`` is not given."""


def _labels(text: str) -> list[str]:
    return [r.strip() for r in text.split("|")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", default=None,
                    help=f"row labels, |-separated, in the report's order (default: {DEFAULT_ROWS}; with --rerender, every "
                         "row of the report, in its JSON's order)")
    ap.add_argument("--bags", default="cheetah-vel/mr", help="the data folder of the trials, <family>/<quality> (default: cheetah-vel/mr)")
    ap.add_argument("--results", default="benchmarks/results/trials", help="trial result files")
    ap.add_argument("--cache", default="runs/cache", help="run directories and teachers")
    ap.add_argument("--out", default="benchmarks/results", help="where the Markdown and JSON go")
    ap.add_argument("--paths-by-task", action="store_true",
                    help="also roll out each old head of every task-end checkpoint (own_path_by_task; slower)")
    ap.add_argument("--name", default="", help="file name stem (default: replay-diagnostics-<family>-<quality>)")
    ap.add_argument("--rerender", action="store_true",
                    help="rewrite the Markdown from the report's existing JSON (<out>/<name>.json) without running anything")
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = _labels(args.rows) if args.rows else None
    name = args.name or f"replay-diagnostics-{args.bags.replace('/', '-')}"
    if args.rerender:
        saved = Path(args.out) / f"{name}.json"
        if not saved.exists():
            raise SystemExit(f"{saved}: no such report to rerender")
        (Path(args.out) / f"{name}.md").write_text(rerender(json.loads(saved.read_text()), rows))
        return
    rows = rows or _labels(DEFAULT_ROWS)
    records = [json.loads(p.read_text()) for p in trial_files(args.results)]
    records = [r for r in records if r["label"] in rows and r["bags"] == args.bags]
    folders: dict[str, tuple] = {}
    floors: dict[tuple[str, int], list[dict[str, float]]] = {}
    teacher_rollouts: dict[str, tuple[float, float, int, np.ndarray]] = {}  # a teacher is shared by every row of its seed
    out = []
    for rec in in_row_order(records, rows):
        run = Path(args.cache) / rec["key"] / "checkpoints" / "latest.pt"
        if not run.exists():
            print(f"{rec['label']} seed {rec['config']['seed']}: no run directory {run.parent.parent}; skipped")
            continue
        bags = str(Path("bags") / rec["bags"])
        if bags not in folders:
            folders[bags] = load_task_folder(bags)
        seq, data = folders[bags]
        cfg = LearnConfig.from_dict(rec["config"])
        if (bags, cfg.seed) not in floors:
            floors[bags, cfg.seed] = task_floors(list(seq.tasks), data, cfg.seed, cfg.eval_episodes, cfg.max_episode_steps)
        ck = load_checkpoint(run)
        policy = MultiHeadPolicy.from_checkpoint_state(ck["policy"])
        last = len(seq) - 1
        task_ends = {k: MultiHeadPolicy.from_checkpoint_state(load_checkpoint(path)["policy"])
                     for k in range(last + 1) if (path := run.with_name(f"task{k}-phase3.pt")).exists()}
        for j in range(last):
            teacher = load_or_train(Path(args.cache) / "teachers", data[j], seq[j], cfg)
            assert teacher is not None
            kept = (ck.get("buffers") or {}).get(str(j))
            buf_obs = kept["obs"].numpy() if kept is not None else None
            head = policy.numpy_head(j)
            norm = policy.normalizers[j]

            def mse(states: np.ndarray, act=head, targets: np.ndarray | None = None) -> float:
                """Head ``act`` against μ_j on ``states`` (``targets``: μ_j's actions there, when known)."""
                return float(np.mean((act(states) - (teacher.act_raw(states) if targets is None else targets)) ** 2))

            def own_path_at(act) -> tuple[float, float]:
                """Return of head ``act`` over the evaluation episodes, and its error against μ_j on the states it visits."""
                r, _, _, path = rollout(act, seq[j], cfg)
                return r, mse(path, act)

            before = task_ends.get(j)
            on_data = teacher.act_raw(data[j].obs)  # μ_j on D_j, shared by the final π and every task-end checkpoint

            if teacher.info["key"] not in teacher_rollouts:
                teacher_rollouts[teacher.info["key"]] = rollout(teacher.act_raw, seq[j], cfg)
            ret, steps, falls, own_path = rollout(head, seq[j], cfg)
            mse_own = mse(own_path)
            mse_d = mse(data[j].obs, targets=on_data)
            data_n = norm(data[j].obs)
            buf_n = None if buf_obs is None else norm(buf_obs)
            t_ret, t_steps, t_falls, teacher_path = teacher_rollouts[teacher.info["key"]]
            out.append({"label": rec["label"], "seed": cfg.seed, "task": j, "final_return": rec["matrix"][last][j],
                        "replayed_return": ret, "falls": falls, "mean_steps": steps, "episodes": cfg.eval_episodes,
                        "teacher_return": t_ret, "teacher_steps": t_steps, "teacher_falls": t_falls,
                        "zero_action": floors[bags, cfg.seed][j]["zero action"],
                        "uniform_random": floors[bags, cfg.seed][j]["uniform random"],
                        "mse_buffer": None if buf_obs is None else mse(buf_obs), "mse_data": mse_d,
                        "mse_teacher_path": mse(teacher_path), "mse_own_path": mse_own,
                        # the last task's end is the final π: its error on D_j and its rollout above are not run again
                        "mse_data_by_task": {k: mse_d if k == last else mse(data[j].obs, pi.numpy_head(j), on_data)
                                             for k, pi in task_ends.items() if k >= j and j in pi.tasks},
                        "own_path_by_task": {k: (ret, mse_own) if k == last else own_path_at(pi.numpy_head(j))
                                             for k, pi in task_ends.items() if k >= j and j in pi.tasks}
                                            if args.paths_by_task else None,
                        "trunk_drift": None if before is None else relative_drift(before.trunk, policy.trunk),
                        "head_drift": None if before is None else relative_drift(before.head(j), policy.head(j)),
                        "coverage": None if buf_obs is None else nearest_distance(data_n, buf_n),
                        "buffer_states": 0 if buf_obs is None else len(buf_obs),
                        **path_distances(norm(own_path), buf_n, data_n)})
        print(rec["label"], cfg.seed, "done")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / f"{name}.json").write_text(json.dumps(out, indent=1) + "\n")
    report = render(out, rows)
    (Path(args.out) / f"{name}.md").write_text(report)
    print(report[report.index("\n\n"):])


if __name__ == "__main__":
    main()
