"""The paper's tables (I-V) and Fig. 2 from method grids run on Ray, with floors and resolved orderings.

One trial = one continual run of (method, seed, setting) on one task folder. Trials run
as Ray tasks (``num_cpus=1`` each): on a local Ray instance using this machine's cores
by default, or on a cluster given its address. The shared teachers μ_i of every seed are
trained first, as Ray tasks of their own, so that no two trials train the same teacher.
Each finished trial leaves a small result file ``<results>/<key>.json`` (matrix, curves,
timings, config), keyed by a hash of the resolved config and the data's content; a table
is assembled from those files, so a grid can be finished in parts and on several machines.

Every table also shows the floors (zero action, uniform random, the data's mean episode)
and the ceiling of distillation (the teachers on their own tasks), and which pairwise
orderings are resolved: a difference of means larger than twice its standard error
(Welch's t > 2, sample std over seeds).
"""

from __future__ import annotations

import csv
import hashlib
import json
import logging
import math
import os
import platform
import re
import time
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ssrl_core.bag import folder_family
from ssrl_core.config import LearnConfig
from ssrl_core.continual import ContinualLearner
from ssrl_core.flags import apply
from ssrl_core.machine import cpu_model
from ssrl_core.metrics import head_losses, plot_method_curves

log = logging.getLogger(__name__)

TABLES: dict[str, dict[str, Any]] = {
    "methods": {"title": "Comparison (Tables I/II)", "rows": [
        ("PackNet", "packnet", {}), ("EWC", "ewc", {}), ("CRIL", "cril", {}), ("Finetune", "finetune", {}),
        ("DGR", "dgr", {}), ("t-DGR", "t-dgr", {}), ("Multitask", "multitask", {}), ("SS-RL", "ss-rl", {})]},
    "ablations": {"title": "Ablations (Table III)", "rows": [
        ("Vanilla ER", "vanilla-er", {}), ("SS-RL w/o PCA", "ss-rl-no-pca", {}), ("SS-RL w/o MBTS", "ss-rl-no-mbts", {}),
        ("SS-RL", "ss-rl", {}), ("SS-RL, data-action replay", "ss-rl", {"replay_target": "data"}),
        ("SS-RL+ (coverage; not the paper's)", "ss-rl-coverage", {}),
        ("SS-RL+ (trunk anchor; not the paper's)", "ss-rl-anchored", {}),
        ("SS-RL+ (own-path states; not the paper's)", "ss-rl-ownpath", {}),
        ("SS-RL+ (jittered replay; not the paper's)", "ss-rl-jitter", {}),
        ("SS-RL+ (jittered replay, no stitching; not the paper's)", "ss-rl-jitter-no-mbts", {}),
        ("SS-RL+ (own-path hold; not the paper's)", "ss-rl-pathhold", {}),
        ("SS-RL+ (jittered hold at DGR's weight; not the paper's)", "ss-rl-jitter-mix", {}),
        ("SS-RL+ (VAE-state hold; not the paper's)", "ss-rl-vaehold", {}),
        ("SS-RL+ (simulator-path hold; a diagnostic, not offline)", "ss-rl-simhold", {}),
        ("SS-RL+ (simulator-path hold at DGR's weight; a diagnostic, not offline)", "ss-rl-simhold-mix", {})]},
    "buffer": {"title": "Buffer size (Table IV)", "rows": [
        (f"SS-RL, buffer {n}", "ss-rl", {"buffer_paper": n}) for n in (50, 100, 150, 200, 300)]},
    "lambda": {"title": "Replay coefficient λ_r (Table V)", "rows": [
        (f"SS-RL, λ_r = {v}", "ss-rl", {"lambda_r": v}) for v in (0.3, 0.7, 1.0, 3.0, 5.0)]},
    "anchor": {"title": "Trunk anchor weight of the variant ss-rl-anchored (not the paper's)", "rows": [
        (f"SS-RL+ (trunk anchor, λ = {v:g}; not the paper's)", "ss-rl-anchored", {"baselines": {"ewc_lambda": v}})
        for v in (1e1, 1e2, 1e3, 1e4)]},
}
"""Row sets of the paper's tables: (label, method, config overrides; ``buffer_paper``: see :func:`buffer_overrides`;
a nested dict changes only the fields it names, as :func:`ssrl_core.flags.apply` does). The ``anchor`` rows are
no table of the paper: the weight λ of ``ss-rl-anchored``'s EWC penalty on the trunk, whose λ = 1e4 row is the
ablation table's trunk-anchor row (same config, same key)."""

PAPER_BUFFER = 150
"""The paper's buffer B_n of its main results (trajectories per task; Table IV's middle row)."""


def buffer_overrides(paper_size: int, base: LearnConfig) -> dict[str, int]:
    """Table IV's row of the paper's buffer ``paper_size`` at the scale of ``base``.

    The paper varies B_n over 50-300 trajectories around its 150. A scale keeps the paper's ratios
    to its own buffer (bench: 20 segments of 100 steps, so 50-300 become 7, 13, 20, 27, 40; paper: the
    sizes themselves), and the PCA candidates (the top-2m trajectories by return) in proportion, so the
    150 row is that scale's SS-RL row."""
    size = max(1, round(base.buffer_size * paper_size / PAPER_BUFFER))
    return {"buffer_size": size, "candidates": max(size, round(base.candidates * size / base.buffer_size))}

PAPER: dict[tuple[str, str], dict[str, tuple[float | None, ...]]] = {
    ("methods", "mr"): {
        "PackNet": (1020.2, 500.3, 1031.5, 314.5, -404.8, 34.4), "EWC": (1016.1, 450.2, 953.6, 342.1, -451.5, 48.3),
        "CRIL": (1340.4, 350.1, 1449.4, 474.3, -334.2, 94.5), "Finetune": (840.3, 602.7, 851.5, 722.4, -569.4, 100.7),
        "DGR": (1390.5, 337.5, 1352.4, 481.1, -400.5, 69.1), "t-DGR": (1408.3, 302.5, 1507.6, 296.4, -372.6, 57.4),
        "Multitask": (1593.4, None, 1583.2, None, -234.5, None), "SS-RL": (1540.3, 239.4, 1601.4, 268.5, -257.7, 32.3)},
    ("methods", "m"): {
        "PackNet": (1149.5, 534.7, 1204.1, 345.7, -384.4, 39.4), "EWC": (1143.1, 493.4, 1149.0, 492.3, -361.1, 68.4),
        "CRIL": (1474.2, 371.3, 1584.7, 510.4, -336.8, 92.1), "Finetune": (1004.5, 565.4, 1042.3, 756.3, -446.1, 94.5),
        "DGR": (1499.4, 391.6, 1512.7, 550.2, -374.4, 71.3), "t-DGR": (1549.5, 337.5, 1659.1, 361.4, -300.4, 61.7),
        "Multitask": (1737.4, None, 1693.7, None, -204.2, None), "SS-RL": (1647.8, 307.5, 1756.1, 317.4, -221.5, 41.2)},
    ("ablations", "mr"): {
        "Vanilla ER": (1202.4, 417.9, 1273.8, 524.7, -431.2, 93.2),
        "SS-RL w/o PCA": (1442.1, 266.6, 1477.5, 314.2, -318.9, 41.7),
        "SS-RL w/o MBTS": (1273.5, 310.4, 1338.7, 396.0, -374.2, 73.9),
        "SS-RL": (1540.3, 239.4, 1601.4, 268.5, -257.7, 32.3)},
    ("buffer", "mr"): {f"SS-RL, buffer {n}": v for n, v in zip((50, 100, 150, 200, 300), (
        (1442.6, 327.9, 1400.8, 318.7, -383.9, 71.6), (1521.4, 295.7, 1585.1, 328.5, -324.1, 37.3),
        (1540.3, 239.4, 1601.4, 268.5, -257.7, 32.3), (1563.2, 204.5, 1647.2, 240.1, -246.1, 33.4),
        (1615.7, 199.4, 1692.1, 220.7, -243.5, 30.4)))},
    ("lambda", "mr"): {f"SS-RL, λ_r = {v}": p for v, p in zip((0.3, 0.7, 1.0, 3.0, 5.0), (
        (1437.3, 209.6, 1425.5, 295.6, -342.4, 79.1), (1598.8, 274.6, 1645.3, 270.5, -273.8, 31.3),
        (1540.3, 239.4, 1601.4, 268.5, -257.7, 32.3), (1449.1, 307.1, 1401.7, 289.7, -308.3, 58.2),
        (1319.3, 234.2, 1219.2, 257.6, -328.9, 77.4)))},
}
"""The paper's (PER, BWT) per family (ant-dir, walker-dir, cheetah-vel), per (table, quality) and row label."""
PAPER_FAMILIES = ("ant-dir", "walker-dir", "cheetah-vel")

RELATIVE_COST = {"ss-rl": 1.5, "ss-rl-no-pca": 1.5, "ss-rl-coverage": 1.5, "ss-rl-anchored": 1.5, "ss-rl-ownpath": 1.6, "ss-rl-jitter": 1.5, "ss-rl-jitter-mix": 1.5, "ss-rl-vaehold": 1.6, "ss-rl-simhold": 1.5, "ss-rl-simhold-mix": 1.5, "ss-rl-jitter-no-mbts": 1.1, "ss-rl-pathhold": 1.6, "multitask": 1.3, "cril": 1.2, "vanilla-er": 1.1,
                 "ss-rl-no-mbts": 1.05, "t-dgr": 1.0, "dgr": 1.0, "ewc": 1.0, "packnet": 1.0, "finetune": 0.7}
"""Wall time of a trial relative to a plain one (measured at bench scale); longest trials are started first."""


@lru_cache(maxsize=None)
def folder_hash(bags: str) -> str:
    """SHA-1 of the ``task-<i>.mcap`` files' bytes of a data folder (a trial's data, wherever it lies)."""
    h = hashlib.sha1()
    for path in sorted(Path(bags).glob("task-*.mcap")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


@dataclass(frozen=True)
class Trial:
    """One run of the grid."""

    label: str
    bags: str
    config: dict[str, Any]

    @property
    def key(self) -> str:
        """Result key: a hash of the resolved config and the data folder's content."""
        text = json.dumps({"data": folder_hash(self.bags), "config": self.config}, sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


def grid(table: str, bags: str, scale: str, seeds: list[int], **overrides: Any) -> list[Trial]:
    """The trials of one table: every row × every seed."""
    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}; expected one of {', '.join(TABLES)}")
    trials, family = [], folder_family(bags)
    base = LearnConfig.for_scale(scale, family, **overrides)
    for label, method, extra in TABLES[table]["rows"]:
        if "buffer_paper" in extra:
            extra = {k: v for k, v in extra.items() if k != "buffer_paper"} | buffer_overrides(extra["buffer_paper"], base)
        for seed in seeds:
            cfg = apply(base, {**extra, "method": method, "seed": seed}).validate()
            trials.append(Trial(label, str(Path(bags).resolve()), cfg.to_dict()))
    return trials


def _result_file(results_dir: str | Path, trial: Trial) -> Path:
    return Path(results_dir) / f"{trial.key}.json"


def trial_files(results_dir: str | Path) -> list[Path]:
    """The trial result files of ``results_dir``, sorted: those named ``<key>.json`` (:attr:`Trial.key`, 16 hex
    digits), and not the reports and diagnostics kept beside them."""
    return sorted(p for p in Path(results_dir).glob("*.json") if re.fullmatch(r"[0-9a-f]{16}", p.stem))


def existing_results(trials: list[Trial], results_dir: str | Path) -> tuple[list[Trial], list[dict[str, Any]]]:
    """The trials whose result file exists, with their results (nothing is trained)."""
    done = [t for t in trials if _result_file(results_dir, t).exists()]
    return done, [{**json.loads(_result_file(results_dir, t).read_text()), "cached": True} for t in done]


def run_trial(trial: Trial, cache: str, data: Any = None, teachers: dict[str, bytes] | None = None,
              key: str | None = None, device: str = "auto") -> dict[str, Any]:
    """Run one trial into ``<cache>/<key>`` (resuming there) on ``device`` and return its results.

    On a Ray worker the trial opens no path of the driver's machine: ``data`` is the data
    folder as the driver read it, ``teachers`` the shared teachers' files (written into this
    machine's ``<cache>/teachers`` when absent) and ``key`` the driver's key of the trial.
    """
    import torch

    torch.set_num_threads(1)
    key = key or trial.key
    run_dir = Path(cache) / key
    teacher_dir = Path(cache) / "teachers"
    for name, blob in (teachers or {}).items():
        _write_once(teacher_dir / name, blob)
    start = time.time()
    results = ContinualLearner(trial.bags, run_dir, LearnConfig.from_dict(trial.config), progress=False,
                               teacher_cache=teacher_dir, data=data, device=device).run()
    return {**results, "trial_wall_s": round(time.time() - start, 1), "host": platform.node(), "cpu": cpu_model()}


def _write_once(path: Path, blob: bytes) -> None:
    """Write ``blob`` to ``path`` atomically unless the file is there already."""
    if path.exists():
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.{os.getpid()}.part")
    tmp.write_bytes(blob)
    tmp.replace(path)


def train_teachers(bags: str, config: dict[str, Any], cache: str, data: Any = None, device: str = "auto"
                   ) -> tuple[list[dict[str, Any]], dict[str, bytes]]:
    """Every task's shared teacher μ_i for one seed's config, into ``<cache>/teachers``: their records and files.

    ``data`` is the folder as the driver read it (on a Ray worker); the files go back to the
    driver, which keeps them in its own cache and hands them to the trials."""
    import torch

    from ssrl_core.bag import load_task_folder
    from ssrl_core.teachers import load_or_train

    torch.set_num_threads(1)
    cfg = LearnConfig.from_dict(config)
    seq, tasks = data if data is not None else load_task_folder(bags)
    infos, files = [], {}
    for task, d in zip(seq.tasks, tasks):
        t = load_or_train(Path(cache) / "teachers", d, task, cfg, device=device)
        assert t is not None
        infos.append(t.info)
        files[f"{t.info['key']}.pt"] = (Path(cache) / "teachers" / f"{t.info['key']}.pt").read_bytes()
    return infos, files


def _write_result(results_dir: str | Path, trial: Trial, results: dict[str, Any]) -> None:
    keep = ("method", "family", "matrix", "episodes", "PER", "BWT", "curves", "stitching", "timings", "teachers", "diagnostics",
            "trial_wall_s", "host", "cpu", "device")
    record = {"key": trial.key, "label": trial.label, "data": folder_hash(trial.bags),
              "bags": f"{Path(trial.bags).parent.name}/{Path(trial.bags).name}", "config": trial.config,
              **{k: results.get(k) for k in keep}}
    path = _result_file(results_dir, trial)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(path)


def _ray_device(device: str, resources: dict[str, float]) -> tuple[int, str]:
    """(GPUs each Ray task asks for, the device it computes on) for ``device`` on a cluster with ``resources``."""
    from ssrl_core.device import parse_device

    kind, _ = parse_device(device)  # Ray picks the GPU: an index names none of them
    has_gpu = resources.get("GPU", 0) >= 1
    if kind == "cpu" or (kind == "auto" and not has_gpu):
        return 0, "cpu"
    if not has_gpu:
        raise ValueError(f"device {device!r} asked for, but the Ray cluster has no GPU (use auto or cpu)")
    return 1, "cuda"  # Ray sets CUDA_VISIBLE_DEVICES to the task's GPU


def trial_estimates(trials: list[Trial], records: list[dict[str, Any]], cpu: str | None = None) -> dict[str, float | None]:
    """Per trial key, its expected wall seconds from finished trials' ``records`` (result files' contents): the median
    ``trial_wall_s`` of those of the same method, data and phase-1 updates; failing that, the median over those of the
    same data, each scaled by :data:`RELATIVE_COST` and updates to this trial's method and updates; None when no
    record shares its data. With ``cpu`` (the CPU model the trials will run on), only the records of that CPU count
    where the data has any, since one trial's wall differs by CPU type; otherwise all of them."""
    def cost(config: dict[str, Any]) -> float:
        return RELATIVE_COST.get(config["method"], 1.0) * config["steps"]

    estimates: dict[str, float | None] = {}
    for t in trials:
        data = [r for r in records if r.get("data") == folder_hash(t.bags) and r.get("trial_wall_s")]
        if cpu is not None and any(r.get("cpu") == cpu for r in data):
            data = [r for r in data if r.get("cpu") == cpu]
        same = [r["trial_wall_s"] for r in data
                if r["config"]["method"] == t.config["method"] and r["config"]["steps"] == t.config["steps"]]
        scaled = [r["trial_wall_s"] / cost(r["config"]) * cost(t.config) for r in data]
        estimates[t.key] = float(np.median(same)) if same else float(np.median(scaled)) if scaled else None
    return estimates


def deadline_at(text: str, now: float | None = None) -> float:
    """``--deadline``: ``HH:MM`` (UTC) as epoch seconds, its next occurrence after ``now`` (default: the time now)."""
    import datetime as dt

    match = re.fullmatch(r"([01]?\d|2[0-3]):([0-5]\d)", text.strip())
    if not match:
        raise ValueError(f"--deadline {text!r}: expected HH:MM (UTC), e.g. 15:08")
    now = time.time() if now is None else now
    today = dt.datetime.fromtimestamp(now, dt.timezone.utc).replace(hour=int(match[1]), minute=int(match[2]),
                                                                     second=0, microsecond=0)
    at = today.timestamp()
    return at if at > now else at + 86400.0


class TrialsFailed(ValueError):
    """Some trials of a grid raised; the others finished and their result files are written."""


def run_grid(trials: list[Trial], cache: str, address: str | None = None, num_cpus: int | None = None,
             results_dir: str | Path | None = None, device: str = "auto", deadline: float | None = None
             ) -> list[dict[str, Any]]:
    """Run the trials whose result file is missing as Ray tasks; return every trial's results in order.

    The driver reads each data folder once and puts it in Ray's object store; the shared
    teachers are trained first (one Ray task per seed and folder) and their files come back
    to the driver's cache; then the trials, longest first, take data and teachers from the
    object store, so no trial opens a path of the driver's machine (a cluster needs no shared
    filesystem). Each result comes back and its file is written as soon as the trial ends. A
    worker that dies is retried (twice); a trial that raises is reported by name and the others
    go on (:class:`TrialsFailed` at the end). A live line gives done / running / waiting, the
    time so far and an estimate of the time left. With ``device`` auto (where the cluster has
    GPUs) or cuda, each Ray task asks for one GPU, which Ray makes its ``cuda:0``.

    With a ``deadline`` (epoch seconds) a trial starts only when a CPU is free and its estimate
    (:func:`trial_estimates`, from the result files of ``results_dir`` and the trials finished so far, those of this
    machine's CPU model first when Ray runs locally) ends it
    before the deadline; one with no estimate starts, with a warning. A trial not started is named in the log
    and left out of the results (its file stays missing, for a later run).
    """
    import ray

    from ssrl_core.bag import load_task_folder

    results_dir = Path(results_dir) if results_dir is not None else Path(cache) / "results"
    todo = [t for t in trials if not _result_file(results_dir, t).exists()]
    todo = list({t.key: t for t in todo}.values())
    todo.sort(key=lambda t: -RELATIVE_COST.get(t.config["method"], 1.0) * t.config["steps"])
    log.info("%d trials, %d with results, %d to run", len(trials), len(trials) - len(todo), len(todo))
    cache = str(Path(cache).resolve())
    started = False
    if todo and not ray.is_initialized():
        ray.init(address=address, num_cpus=None if address else num_cpus, include_dashboard=False,
                 log_to_driver=False, logging_level=logging.WARNING)
        started = True
    failures: list[str] = []
    try:
        if todo:
            data = {b: ray.put(load_task_folder(b)) for b in sorted({t.bags for t in todo})}  # read once, here
            keys = {t.key: t.key for t in todo}  # computed on the driver, where the folders are
            teacher_jobs: dict[tuple, tuple[str, dict[str, Any]]] = {}
            job_of: dict[str, tuple] = {}
            for t in todo:
                if t.config["schedule"] == "sequential":
                    c = t.config
                    job = (t.bags, c["seed"], json.dumps(c["teacher"]), c["teacher_steps"], c["batch_size"],
                           c["eval_episodes"], c["max_episode_steps"])
                    teacher_jobs.setdefault(job, (t.bags, c))
                    job_of[t.key] = job
            start = time.time()
            gpus, where = _ray_device(device, ray.cluster_resources())
            remote_teachers = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=2)(train_teachers)
            refs = {job: remote_teachers.remote(b, c, cache, data[b], where) for job, (b, c) in teacher_jobs.items()}
            teacher_files = {}
            for job, ref in refs.items():
                _, files = ray.get(ref)
                for name, blob in files.items():
                    _write_once(Path(cache) / "teachers" / name, blob)
                teacher_files[job] = ray.put(files)
            log.info("shared teachers of %d seed(s) ready in %.0f s", len(teacher_jobs), time.time() - start)
            remote = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=2)(run_trial)
            cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
            records = [json.loads(p.read_text()) for p in trial_files(results_dir)] if deadline is not None else []
            here = cpu_model() if address is None else None  # a local Ray runs the trials on this machine's CPU
            waiting, pending, not_started = list(todo), {}, []
            start, finished = time.time(), 0

            def submit() -> None:  # every trial at once, or with a deadline one per free CPU, as long as it can end
                estimates = trial_estimates(waiting, records, here) if deadline is not None else {}
                while waiting and (deadline is None or len(pending) < cpus):
                    t = waiting.pop(0)
                    need = estimates.get(t.key)
                    if deadline is not None and need is not None and time.time() + need > deadline:
                        not_started.append(t)
                        log.warning("not started: %s (seed %d) needs about %.0f s, %.0f s left before the deadline",
                                    t.label, t.config["seed"], need, deadline - time.time())
                        continue
                    if deadline is not None and need is None:
                        log.warning("%s (seed %d): no finished trial on this data to estimate it by; started",
                                    t.label, t.config["seed"])
                    pending[remote.remote(t, cache, data[t.bags], teacher_files.get(job_of.get(t.key)), keys[t.key],
                                          where)] = t

            submit()
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                trial = pending.pop(done[0])
                finished += 1
                try:
                    _write_result(results_dir, trial, ray.get(done[0]))
                    records.append(json.loads(_result_file(results_dir, trial).read_text()))
                except Exception as exc:  # RayTaskError from the trial; the others go on
                    cause = getattr(exc, "cause", None) or exc
                    failures.append(f"{trial.label} (seed {trial.config['seed']}): {type(cause).__name__}: {cause}")
                    log.error("trial %s seed %d failed: %s", trial.label, trial.config["seed"], cause)
                submit()
                elapsed = time.time() - start
                left = elapsed / finished * (len(pending) + len(waiting))  # at the throughput so far
                log.info("%d/%d trials done (%d failed), %d running, %d waiting; %.0f s so far, about %.0f s left",
                         finished, len(todo), len(failures), min(cpus, len(pending)),
                         max(0, len(pending) - cpus) + len(waiting), elapsed, left if pending else 0)
            if not_started:
                log.warning("%d trial(s) not started before the deadline: %s", len(not_started),
                            ", ".join(f"{t.label} (seed {t.config['seed']})" for t in not_started))
    finally:
        if started:
            ray.shutdown()
    if failures:
        raise TrialsFailed(f"{len(failures)} of {len(todo)} trials failed (the others are kept): " + "; ".join(failures))
    fresh = {t.key for t in todo}
    return [{**json.loads(_result_file(results_dir, t).read_text()), "cached": t.key not in fresh} for t in trials
            if _result_file(results_dir, t).exists()]  # all of them, unless a deadline left some unstarted


# --- floors, ceilings and resolved orderings ------------------------------------------

def task_floors(bags: str, seed: int, eval_episodes: int, max_episode_steps: int) -> list[dict[str, float]]:
    """:func:`ssrl_core.evaluate.task_floors` of a data folder."""
    from ssrl_core.bag import load_task_folder
    from ssrl_core.evaluate import task_floors as floors_of

    seq, data = load_task_folder(bags)
    return floors_of(list(seq.tasks), data, seed, eval_episodes, max_episode_steps)


def seed_floors(bags: str, seeds: list[int], eval_episodes: int, max_episode_steps: int,
                cache: str | Path | None = None) -> list[list[dict[str, float]]]:
    """:func:`task_floors` of each seed, in order. With ``cache``, each seed's are kept in ``<cache>/floors/`` under
    the folder's content hash and the evaluation settings, and read from there the next time (they take
    minutes of rollouts and depend on nothing else)."""
    from ssrl_core.bag import load_task_folder
    from ssrl_core.evaluate import task_floors as floors_of

    folder = None  # read once, for every seed that is not cached
    stem = folder_hash(str(Path(bags).resolve()))[:16] if cache is not None else ""
    per_seed = []
    for seed in seeds:
        path = None if cache is None else Path(cache) / "floors" / f"{stem}-seed{seed}-ep{eval_episodes}-h{max_episode_steps}.json"
        if path is not None and path.exists():
            per_seed.append(json.loads(path.read_text()))
            continue
        folder = folder or load_task_folder(bags)
        seq, data = folder
        tasks = floors_of(list(seq.tasks), data, seed, eval_episodes, max_episode_steps)
        if path is not None:
            _write_once(path, json.dumps(tasks).encode())
        per_seed.append(tasks)
    return per_seed


FLOOR_NAMES = ("zero action", "uniform random", "data, mean episode")


def floor_means(per_seed: list[list[dict[str, float]]]) -> dict[str, list[float]]:
    """PER-like floor rows (means over tasks) of :func:`seed_floors`, per seed: zero action, uniform random; and the
    data's mean episode (one value: it does not depend on the seed)."""
    rows = {name: [float(np.mean([t[name] for t in tasks])) for tasks in per_seed] for name in FLOOR_NAMES[:2]}
    rows["data, mean episode"] = [float(np.mean([t["data, mean episode"] for t in per_seed[0]]))]
    return rows


def floors(bags: str, seeds: list[int], eval_episodes: int, max_episode_steps: int,
           cache: str | Path | None = None) -> dict[str, list[float]]:
    """:func:`floor_means` of :func:`seed_floors` (cached as it says)."""
    return floor_means(seed_floors(bags, seeds, eval_episodes, max_episode_steps, cache))


def task_floor_rows(per_seed: list[list[dict[str, float]]]) -> dict[str, list[float]]:
    """The floors per task of :func:`seed_floors` (means over seeds): what each head's final return in a table's
    per-task section is set against."""
    return {name: [float(np.mean([tasks[i][name] for tasks in per_seed])) for i in range(len(per_seed[0]))]
            for name in FLOOR_NAMES}


def teacher_sets(results: list[dict[str, Any]]) -> dict[tuple[int, tuple[float, ...]], float]:
    """Each distinct set of teachers the trials distilled: (seed, own-task returns) → their mean (the ceiling).

    A seed's teachers have one cache key wherever they are trained, but retrained on another CPU they
    compute differently and are another set (their recorded returns differ); each set is one sample."""
    n_tasks = len(results[0]["matrix"])
    sets: dict[tuple[int, tuple[float, ...]], float] = {}
    for r in results:
        if r.get("teachers") and len(r["teachers"]) == n_tasks:
            returns = tuple(float(info["return"]) for info in r["teachers"].values())
            sets[(r["config"]["seed"], returns)] = float(np.mean(returns))
    return dict(sorted(sets.items()))


CEILING = "teachers μ_i on their own tasks (ceiling)"


def ceiling_row(sets: dict[tuple[int, tuple[float, ...]], float]) -> dict[str, list[float]]:
    """The teachers' ceiling as a floor row, ``{CEILING: each distinct set's mean}``, from
    :func:`teacher_sets`; empty where no result file records its teachers."""
    return {CEILING: list(sets.values())} if sets else {}


MIN_SEEDS = 3
"""Fewest seeds of a row for it to take part in a resolved ordering."""

LIST_SEP = "; "
"""Between the row labels of a resolved-ordering cell: labels such as "SS-RL, data-action replay" hold commas."""


def resolved(a: list[float], b: list[float]) -> float | None:
    """Welch's t of mean(a) - mean(b) (sample std; a single value counts as exact); None when not computable."""
    if not a or not b or (len(a) < 2 and len(b) < 2):
        return None
    va = np.var(a, ddof=1) / len(a) if len(a) > 1 else 0.0
    vb = np.var(b, ddof=1) / len(b) if len(b) > 1 else 0.0
    se = float(np.sqrt(va + vb))
    diff = float(np.mean(a) - np.mean(b))
    if se == 0:  # exact values on both sides: any difference is resolved, none is not (e.g. PackNet's BWT 0 against 0)
        return math.copysign(math.inf, diff) if diff else 0.0
    return diff / se


def tested(a: list[float], b: list[float], least: int = MIN_SEEDS) -> float | None:
    """:func:`resolved` where each side holds at least ``least`` values (the tables' rule for an ordering), else None."""
    return None if min(len(a), len(b)) < least else resolved(a, b)


def t_cell(t: float | None) -> str:
    """A table cell of Welch's t: – where there is none, in bold where |t| > 2 (resolved)."""
    return "–" if t is None else (f"**{t:+.2f}**" if abs(t) > 2 else f"{t:+.2f}")


def mean_std(values: list[float | None]) -> str:
    """A table cell: "mean ± sample std" of the values given (None left out), the value alone for one, – for none."""
    vals = [v for v in values if v is not None]
    if not vals:
        return "–"
    return f"{np.mean(vals):.1f} ± {np.std(vals, ddof=1):.1f}" if len(vals) > 1 else f"{vals[0]:.1f}"


def _teachers(teacher: dict[str, Any]) -> str:
    """The teachers' kind in a table's caption: TD3+BC at its α, or behaviour cloning (α = 0)."""
    return "Behaviour-cloning (TD3+BC's α = 0)" if teacher["alpha"] == 0 else f"TD3+BC (α = {teacher['alpha']:g})"


def _buffers(trials: list[Trial]) -> str:
    """The buffer of a table's trials: one size, or each row's (Table IV) in segments of ``segment_length`` steps."""
    sizes = {t.label: t.config["buffer_size"] for t in trials}
    if len(set(sizes.values())) == 1:
        return str(next(iter(sizes.values())))
    return ("per row (segments of " + str(trials[0].config["segment_length"]) + " steps): "
            + ", ".join(f"{label}: {n}" for label, n in sizes.items()))


def against_rows(trials: list[Trial], results: list[dict[str, Any]]) -> dict[str, tuple[list[float], list[float], set[str]]]:
    """Per row label of a table's trials: (PER per seed, BWT per seed, trial keys); :func:`write_table` reads its own
    rows through it, and another table's for its ``against``."""
    rows: dict[str, tuple[list[float], list[float], set[str]]] = {}
    for t, r in zip(trials, results):
        per, bwt, keys = rows.setdefault(t.label, ([], [], set()))
        per.append(r["PER"])
        keys.add(t.key)
        if r["BWT"] is not None:
            bwt.append(r["BWT"])
    return rows


def _against_section(table: str, per: dict[str, list[float]], bwt: dict[str, list[float]], keys: set[str],
                     other: dict[str, tuple[list[float], list[float], set[str]]]) -> list[str]:
    """Welch's t (:func:`resolved`) of every row of this table against every row of another, PER and BWT; a row
    of the other table made of this table's own trials (same label, or the same trials by another name) is left out."""
    labels = [o for o in other if o not in per and not other[o][2] <= keys]
    if not labels:
        return []
    md = [f"\n## Against the rows of the {TABLES[table]['title']} table\n\n"
          f"Welch's t of this table's row minus that row, over their result files (same data, scale and teachers), "
          f"PER / BWT; in bold where |t| > 2 (a negative BWT t: this row forgets less). Only rows of at least "
          f"{MIN_SEEDS} seeds are tested.\n\n",
          "| row | " + " | ".join(labels) + " |\n|---|" + "---:|" * len(labels) + "\n"]
    for label, values in per.items():
        cells = []
        for o in labels:
            op, ob, _ = other[o]
            tp = tested(values, op)
            tb = tested(bwt.get(label, []), ob) if tp is not None else None
            cells.append(f"{t_cell(tp)} / {t_cell(tb)}")
        md.append(f"| {label} | " + " | ".join(cells) + " |\n")
    return md


def _mean_of(values: list[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def per_task_rows(rows: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, list[float | None]]]:
    """Eq. (14) per task, means over a row's seeds: ``final`` = head i's return after the last task, a[N][i] (PER is
    their mean); ``lost`` = an old head's return right after its own task minus its final one, a[i][i] − a[N][i]
    (BWT is their mean); None where not evaluated (Multitask has no a[i][i])."""
    out = {}
    for label, rs in rows.items():
        n = len(rs[0]["matrix"])
        losses = [head_losses(r["matrix"]) for r in rs]
        out[label] = {"final": [_mean_of([r["matrix"][-1][i] for r in rs]) for i in range(n)],
                      "lost": [_mean_of([lost[i] for lost in losses]) for i in range(n - 1)]}
    return out


def _per_task_section(per_task: dict[str, dict[str, list[float | None]]],
                      floors_by_task: dict[str, list[float]]) -> list[str]:
    """The Markdown of :func:`per_task_rows` with the floors per task beside the final returns."""
    n = len(next(iter(per_task.values()))["final"])
    def cells(values: list[float | None]) -> str:
        return " | ".join("–" if v is None else f"{v:.1f}" for v in values)
    md = ["\n## Per task: where PER and BWT come from\n\n"
          "Head i's final return a[N][i] (PER is their mean) and, for the old heads, what it lost from right after "
          "its own task to the end, a[i][i] − a[N][i] (BWT is their mean); means over the row's seeds, – where not "
          "evaluated. Floors per task in italics, means over seeds (the teachers': over the distinct teacher sets).\n\n",
          "| row | " + " | ".join(f"final {i}" for i in range(n)) + " | " + " | ".join(f"lost {i}" for i in range(n - 1))
          + " |\n|---|" + "---:|" * (2 * n - 1) + "\n"]
    for label, r in per_task.items():
        md.append(f"| {label} | {cells(r['final'])} | {cells(r['lost'])} |\n")
    for label, values in floors_by_task.items():
        md.append(f"| *{label}* | {cells(values)} | " + " | ".join("" for _ in range(n - 1)) + " |\n")
    return md


def _cpus(results: list[dict[str, Any]]) -> str:
    """The paragraph naming the CPUs the trials ran on (their files' ``cpu``), warning when there are several, and
    naming the CPUs of the teachers' records where they differ: the ceiling row is those records."""
    counts = Counter(r.get("cpu") or "not recorded" for r in results)
    named = ", ".join(f"{cpu} ({n} trial{'s' if n > 1 else ''})" for cpu, n in sorted(counts.items()))
    teacher_cpus = sorted({info["cpu"] for r in results for info in (r.get("teachers") or {}).values()
                           if isinstance(info, dict) and info.get("cpu")} - set(counts))
    ceiling = ("" if not teacher_cpus else
               f" The teachers' ceiling is their own-task returns as recorded where they were trained "
               f"({', '.join(teacher_cpus)}), not on the trials' CPU: one policy evaluated on another CPU type can "
               "return otherwise.")
    if len(counts) == 1:
        return f"Trials ran on: {named}.{ceiling}\n\n"
    return (f"**The trials ran on {len(counts)} CPU types**: {named}. Another CPU trains another policy from the same "
            f"key, so rows compare only where one CPU type ran them all.{ceiling}\n\n")


def write_table(table: str, trials: list[Trial], results: list[dict[str, Any]], out_dir: str | Path, name: str,
                floor_rows: dict[str, list[float]] | None = None,
                against: dict[str, dict[str, tuple[list[float], list[float], set[str]]]] | None = None,
                floor_tasks: dict[str, list[float]] | None = None) -> Path:
    """Markdown and CSV (PER ↑, BWT ↓ of Eq. 14, mean ± std over seeds; each seed's PER; floors; resolved
    orderings), the per-task section and its CSV ``<name>-tasks.csv`` (:func:`per_task_rows`, beside the teachers'
    own-task returns and ``floor_tasks``, :func:`task_floor_rows`) and the curves PNG. ``against``: per other
    table, its rows (:func:`against_rows`); the Markdown then also gives every row's t against each of them."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: dict[str, list[dict[str, Any]]] = {}
    by_seed: dict[str, dict[int, float]] = {}
    for t, r in zip(trials, results):
        rows.setdefault(t.label, []).append(r)
        by_seed.setdefault(t.label, {})[t.config["seed"]] = r["PER"]
    family = results[0]["family"]
    quality = Path(trials[0].bags).name
    seeds = sorted({t.config["seed"] for t in trials})
    own = against_rows(trials, results)
    per = {label: p for label, (p, _, _) in own.items()}
    bwt = {label: b for label, (_, b, _) in own.items()}
    sets = teacher_sets(results)
    extra = {**ceiling_row(sets), **(floor_rows or {})}
    set_seeds = [seed for seed, _ in sets]
    retrained = len({seed for seed in set_seeds if set_seeds.count(seed) > 1})
    everything = {**per, **extra}
    paper = PAPER.get((table, quality), {})
    col = PAPER_FAMILIES.index(family) if family in PAPER_FAMILIES else None
    c = trials[0].config
    where = f"{Path(trials[0].bags).parent.name}/{Path(trials[0].bags).name}"
    md = [f"# {TABLES[table]['title']}: {family} {quality.upper()} ({where})\n\n",
          f"{_teachers(c['teacher'])} teachers, {c['teacher_steps']} updates ({c['schedule']}), π updates {c['steps']} per task, batch {c['batch_size']}, "
          f"buffer {_buffers(trials)}, {c['eval_episodes']} evaluation episodes; seeds {seeds}; mean ± std (sample) "
          f"over seeds. *Resolved*: rows whose PER this row exceeds by more than twice the standard error of the "
          f"difference (Welch's t > 2); for BWT, rows it forgets less than by the same test; only rows of at least "
          f"{MIN_SEEDS} seeds take part (the data's mean episode is a constant). Floors in italics."
          + (f" The teachers' row counts each distinct set of teachers: {retrained} seed(s) were distilled from "
             f"teachers retrained on another machine (same key, other returns), so its count exceeds the seeds'."
             if retrained else "") + "\n\n",
          _cpus(results),
          "| method | seeds | PER ↑ | BWT ↓ | PER resolved above | BWT resolved below | paper PER | paper BWT | PER per seed |\n"
          "|---|---:|---:|---:|---|---|---:|---:|---|\n"]
    with open(out / f"{name}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "family", "quality", "seeds", "PER_mean", "PER_std", "BWT_mean", "BWT_std", "floor",
                    "PER_per_seed"])
        def eligible(label: str, values: list[float]) -> bool:
            """Part of a resolved claim: a row of at least MIN_SEEDS seeds, or a constant (the data's mean episode)."""
            return len(values) >= MIN_SEEDS or label == "data, mean episode"

        for label, values in everything.items():
            is_floor = label in extra
            ok = eligible(label, values)
            above = [o for o, v in everything.items()
                     if o != label and ok and eligible(o, v) and (resolved(values, v) or 0) > 2]
            below = [o for o, v in bwt.items() if o != label and label in bwt and len(bwt[label]) >= MIN_SEEDS
                     and len(v) >= MIN_SEEDS and (resolved(v, bwt[label]) or 0) > 2]
            p = paper.get(label)
            pp = f"{p[2 * col]:.1f}" if p and col is not None else ""
            pb = f"{p[2 * col + 1]:.1f}" if p and col is not None and p[2 * col + 1] is not None else ""
            name_cell = f"*{label}*" if is_floor else label
            seed_pers = [] if is_floor else [f"{s}: {v:.1f}" for s, v in sorted(by_seed[label].items())]
            md.append(f"| {name_cell} | {len(values)} | {mean_std(values)} | {'–' if is_floor else mean_std(bwt.get(label, []))} | "
                      f"{LIST_SEP.join(above)} | {LIST_SEP.join(below)} | {pp} | {pb} | {', '.join(seed_pers)} |\n")
            b = bwt.get(label, []) if not is_floor else []
            w.writerow([label, family, quality, len(values), np.mean(values), np.std(values, ddof=1) if len(values) > 1 else 0.0,
                        np.mean(b) if b else "", np.std(b, ddof=1) if len(b) > 1 else "", int(is_floor),
                        ";".join(seed_pers)])
    for other_table, other in (against or {}).items():
        md += _against_section(other_table, per, bwt, {t.key for t in trials}, other)
    per_task = per_task_rows(rows)
    n_tasks = len(results[0]["matrix"])
    floors_by_task = ({CEILING: [float(np.mean([ret[i] for _, ret in sets])) for i in range(n_tasks)]}
                      if sets else {})
    floors_by_task |= {k: v for k, v in (floor_tasks or {}).items() if len(v) == n_tasks}
    md += _per_task_section(per_task, floors_by_task)
    with open(out / f"{name}-tasks.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "floor", "kind", "task", "mean"])
        for label, r in per_task.items():
            for kind, values in r.items():
                w.writerows([label, 0, kind, i, "" if v is None else v] for i, v in enumerate(values))
        for label, values in floors_by_task.items():
            w.writerows([label, 1, "final", i, v] for i, v in enumerate(values))
    (out / f"{name}.md").write_text("".join(md))
    curves = {label: [r["curves"] for r in rs] for label, rs in rows.items()}
    plot_method_curves(curves, out / f"{name}-curves.png", f"{TABLES[table]['title']}, {family}")
    return out / f"{name}.md"


def trial_summary(trials: list[Trial], results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per trial: label, seed, key, PER, BWT, training seconds (sum of its phases), machine, whether it was already done."""
    return [{"label": t.label, "seed": t.config["seed"], "key": t.key, "PER": r["PER"], "BWT": r["BWT"],
             "seconds": round(sum(r["timings"].values()), 1), "host": r.get("host"), "cached": r["cached"]}
            for t, r in zip(trials, results)]


__all__ = ["TABLES", "PAPER", "PAPER_BUFFER", "buffer_overrides", "Trial", "TrialsFailed", "existing_results", "floors", "floor_means", "seed_floors", "task_floors", "task_floor_rows", "per_task_rows", "grid", "resolved", "run_grid", "run_trial", "trial_estimates", "deadline_at",
           "train_teachers", "against_rows",
           "write_table", "trial_summary"]
