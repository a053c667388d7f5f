"""The continual offline learner: Algorithm 1 of the paper over a task sequence.

For each task i: **Phase 1** trains the TD3+BC teacher μ_i on D_i (first, cached and
shared by every method: :mod:`ssrl_core.teachers`; or, with ``schedule="joint"``, in the
same loop as π) and the multi-head policy π by Dual Behaviour Cloning (Eq. 13) while
replaying the buffers B_j of earlier tasks; **Phase 2** fits the stitching models (Eqs.
1-6); **Phase 3** stitches D_i into D̂_i, selects B_i by PCA similarity (Eqs. 7-11) and
labels B_i's states with μ_i(s) (the replay target of OER's DBC code); then every learned
head j ≤ i is evaluated in MuJoCo, filling a[i][j] for PER/BWT (Eq. 14).
A checkpoint is written after every phase; a run resumes from the last one and, each
phase being seeded from (seed, task, phase), reaches the same result. Everything computes
on one device (:mod:`ssrl_core.device`): the data go there once, batches are drawn there,
and checkpoints hold CPU tensors.
"""

from __future__ import annotations

import copy
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from ssrl_core.bag import load_task_folder
from ssrl_core.baselines import TaskContext, make_method
from ssrl_core.checkpoint import load_checkpoint, on_host, save_checkpoint
from ssrl_core.config import LearnConfig
from ssrl_core.data import TransitionArrays
from ssrl_core.device import describe, generator, resolve_device, tensor
from ssrl_core.evaluate import episode_returns, task_floors
from ssrl_core.metrics import matrix_markdown, per_bwt, plot_curves
from ssrl_core.networks import Normalizer, set_seed
from ssrl_core.policy import MultiHeadPolicy, relative_drift
from ssrl_core.selection import split_trajectories
from ssrl_core.td3bc import TD3BC
from ssrl_core.teachers import Teacher, load_or_train

log = logging.getLogger(__name__)

PHASES = (1, 2, 3)


@dataclass
class RunState:
    """What a checkpoint restores: progress, π, the buffers and the results so far."""

    task: int = 0
    phase: int = 0
    policy: MultiHeadPolicy | None = None
    buffers: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    matrix: list[list[float | None]] = field(default_factory=list)
    episodes: list[list[list[float] | None]] = field(default_factory=list)
    """Beside ``matrix``: the evaluation episodes' returns whose mean is each entry (how much one episode moves it)."""
    curves: dict[str, list[tuple[int, float]]] = field(default_factory=dict)
    stitching: dict[str, dict[str, float]] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    teachers: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Per task name: what the shared teacher's cache records (key, training time, own-task return)."""
    diagnostics: list[dict[str, Any]] = field(default_factory=list)
    """At every curve point: old heads' error on their buffers and the trunk's drift (see ``_curve_point``)."""


class ReplayBatches:
    """Eq. (13)'s replay term over the buffers B_j (j < task), at a bounded cost per update.

    One batch of fixed size is spread over the old buffers: each sample picks a buffer j
    uniformly, then a stored state of it, so the batch mean of (π_j(s) - target)² is an
    unbiased estimate of (1/(i-1)) Σ_j E_{B_j} (π_j(s) - target)², whatever the number of tasks.
    The buffers lie on the policy's device. The one host round trip of an update is here:
    how many of the batch's samples fall on each buffer (kept so that CPU runs draw exactly
    the batches they drew before devices existed).
    """

    def __init__(self, buffers: dict[int, tuple[np.ndarray, np.ndarray]], policy: MultiHeadPolicy, task: int):
        olds = sorted(j for j in buffers if j < task)
        self.heads = olds
        self.device = next(policy.parameters()).device
        self.obs = [tensor(policy.normalizers[j](buffers[j][0]), self.device) for j in olds]
        self.targets = [tensor(buffers[j][1], self.device) for j in olds]

    def __bool__(self) -> bool:
        return bool(self.heads)

    def loss(self, policy: MultiHeadPolicy, batch_size: int, gen: torch.Generator) -> torch.Tensor:
        """Mean squared error of the sampled replay batch (zero when there is no old buffer)."""
        if not self.heads:
            return torch.zeros((), device=self.device)
        which = torch.randint(len(self.heads), (batch_size,), generator=gen, device=self.device)
        total = torch.zeros((), device=self.device)
        for k, j in enumerate(self.heads):
            n = int((which == k).sum())
            if n == 0:
                continue
            i = torch.randint(len(self.obs[k]), (n,), generator=gen, device=self.device)
            total = total + ((policy(self.obs[k][i], j) - self.targets[k][i]) ** 2).sum()
        return total / (batch_size * self.targets[0].shape[1])


Event = Callable[[str, dict[str, Any]], None]


def _progress_of(path: Path) -> tuple[int, int]:
    """(task, phase) of ``task<i>-phase<p>.pt``."""
    task, phase = path.stem.removeprefix("task").split("-phase")
    return int(task), int(phase)


def _phase_seed(seed: int, task: int, phase: int) -> int:
    return seed * 100_003 + task * 101 + phase


class ContinualLearner:
    """Runs Algorithm 1 over the tasks of a dataset folder, checkpointing into ``run_dir``.

    Args:
        bags: folder with ``task-<i>.mcap`` of one family and quality.
        run_dir: where checkpoints, config and results go.
        cfg: the run's settings.
        on_event: called with (kind, info) at phase starts/ends, evaluations and checkpoints.
        should_stop: polled between updates; True stops the run after the last complete checkpoint.
        progress: show tqdm progress bars.
        teacher_cache: folder of the shared teachers μ_i (``schedule="sequential"``); default
            ``teachers/`` beside ``run_dir``.
        data: the folder's (sequence, per-task transitions) when already read (a Ray trial gets
            them from the object store); ``bags`` then only names them.
        device: ``auto`` (a CUDA GPU when there is one), ``cpu`` or ``cuda[:N]``; where this
            run computes, not part of its config (a run may resume on another device).
    """

    def __init__(self, bags: str | Path, run_dir: str | Path, cfg: LearnConfig, on_event: Event | None = None,
                 should_stop: Callable[[], bool] | None = None, progress: bool = True,
                 teacher_cache: str | Path | None = None, data: tuple[Any, list[TransitionArrays]] | None = None,
                 device: str | torch.device = "auto"):
        self.cfg = cfg.validate()
        self.device = resolve_device(device)
        self.teacher_cache = Path(teacher_cache) if teacher_cache is not None else Path(run_dir).parent / "teachers"
        self.sequence, self.data = data if data is not None else load_task_folder(bags)
        self.bags = str(bags)
        self.run_dir = Path(run_dir)
        self.ckpt_dir = self.run_dir / "checkpoints"
        self.on_event = on_event or (lambda kind, info: None)
        self.should_stop = should_stop or (lambda: False)
        self.progress = progress
        self.obs_dim = int(self.data[0].obs.shape[1])
        self.act_dim = int(self.data[0].actions.shape[1])
        self.trajectories = [split_trajectories(d, cfg.segment_length) for d in self.data]
        self.method = make_method(cfg, self.obs_dim, self.act_dim, self.device) if cfg.method != "multitask" else None
        self.stopped = False
        self._last_curve = ""

    # --- checkpoints -------------------------------------------------------------
    def _save(self, state: RunState) -> Path:
        path = self.ckpt_dir / f"task{state.task}-phase{state.phase}.pt"
        save_checkpoint(path, self._payload(state))
        self.on_event("checkpoint", {"path": str(path), "task": state.task, "phase": state.phase})
        return path

    def _payload(self, state: RunState) -> dict[str, Any]:
        assert state.policy is not None
        return {
            "config": self.cfg.to_dict(), "sequence": self.sequence.to_dict(), "bags": self.bags,
            "family": self.sequence.family, "obs_dim": self.obs_dim, "act_dim": self.act_dim,
            "policy": state.policy.checkpoint_state(),
            "progress": {"task": state.task, "phase": state.phase},
            "buffers": {str(k): {"obs": torch.from_numpy(o), "actions": torch.from_numpy(a)} for k, (o, a) in state.buffers.items()},
            "results": {"matrix": state.matrix, "episodes": state.episodes, "curves": state.curves, "stitching": state.stitching, "timings": state.timings,
                        "teachers": json.dumps(state.teachers), "diagnostics": json.dumps(state.diagnostics)},
            "method_state": self.method.state() if self.method is not None else {},
        }

    def _restore(self) -> RunState | None:
        latest = self.ckpt_dir / "latest.pt"
        if not latest.exists():
            return None
        try:
            ck = load_checkpoint(latest)
        except ValueError as exc:  # fall back to the newest intact phase checkpoint
            intact = None
            for path in sorted(self.ckpt_dir.glob("task*-phase*.pt"), key=_progress_of, reverse=True):
                try:
                    ck, intact = load_checkpoint(path), path
                    break
                except ValueError:
                    continue
            if intact is None:
                raise ValueError(f"{exc}; and no intact task<i>-phase<p>.pt in {self.ckpt_dir}") from None
            log.warning("%s; resuming from %s instead", exc, intact)
            latest = intact
        if ck["config"] != self.cfg.to_dict():
            raise ValueError(f"{latest} was written with another config; use another run directory")
        grown = 0
        if ck["sequence"] != self.sequence.to_dict():
            grown = self._grown_by(ck, latest)
        res = ck["results"]
        state = RunState(
            task=ck["progress"]["task"], phase=ck["progress"]["phase"],
            policy=MultiHeadPolicy.from_checkpoint_state(ck["policy"]).to_device(self.device),
            buffers={int(k): (v["obs"].numpy(), v["actions"].numpy()) for k, v in ck["buffers"].items()},
            matrix=res["matrix"], episodes=res.get("episodes", []), curves={k: [tuple(p) for p in v] for k, v in res["curves"].items()},
            stitching=res["stitching"], timings=res["timings"], teachers=json.loads(res.get("teachers", "{}")),
            diagnostics=json.loads(res.get("diagnostics", "[]")),
        )
        if self.method is not None:
            self.method.load_state(ck["method_state"])
        if grown:
            state.matrix = [row + [None] * grown for row in state.matrix]
            state.episodes = [row + [None] * grown for row in state.episodes]
            log.info("continuing the finished run of %d tasks with %d new task(s): %s", len(self.sequence) - grown, grown,
                     ", ".join(t.name for t in self.sequence.tasks[-grown:]))
        log.info("resuming after task %d phase %d from %s", state.task, state.phase, latest)
        return state

    def _grown_by(self, ck: dict[str, Any], latest: Path) -> int:
        """How many tasks the data folder adds to a finished run's sequence; ValueError when it is another sequence.

        A run that learned tasks 0 .. k-1 continues with tasks k .. n-1 of the same sequence
        (a robot's new recordings) without training the first k again."""
        old = ck["sequence"]
        mine = self.sequence.to_dict()
        prefix = {**mine, "tasks": mine["tasks"][: len(old["tasks"])]}
        finished = ck["progress"]["task"] == len(old["tasks"]) - 1 and ck["progress"]["phase"] == 3
        if prefix != old or len(mine["tasks"]) <= len(old["tasks"]):
            raise ValueError(f"{latest} belongs to another task sequence; use another run directory")
        if not finished or self.cfg.method == "multitask":
            raise ValueError(f"{latest} is an unfinished run (or multitask, which learns all tasks at once) of the first "
                             f"{len(old['tasks'])} tasks; new tasks can only follow a finished sequential run")
        return len(mine["tasks"]) - len(old["tasks"])

    # --- the loop ----------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Run (or resume) the whole sequence; returns the results written to ``results.json``."""
        torch.set_num_threads(self.cfg.threads)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "config.json").write_text(json.dumps({"config": self.cfg.to_dict(), "bags": self.bags,
                                                              "sequence": self.sequence.to_dict()}, indent=2) + "\n")
        state = self._restore()
        if state is None:
            set_seed(_phase_seed(self.cfg.seed, 0, 0))
            policy = MultiHeadPolicy(self.obs_dim, self.act_dim, self.cfg.policy_hidden).to_device(self.device)
            state = RunState(task=0, phase=0, policy=policy)
        if self.cfg.method == "multitask":
            if state.phase < 1:
                self._multitask(state)
        else:
            task, phase = (state.task, state.phase) if state.phase < 3 else (state.task + 1, 0)
            while task < len(self.sequence) and not self.stopped:
                for p in PHASES:
                    if p <= phase:
                        continue
                    if self.should_stop():
                        self.stopped = True
                        break
                    state.task, state.phase = task, p
                    try:
                        self._phase(state, task, p)
                    except _Stop:
                        break
                    self._save(state)
                task, phase = task + 1, 0
        if self.stopped:
            log.info("stopped; the last complete checkpoint is %s", self.ckpt_dir / "latest.pt")
            return {"stopped": True}
        return self._write_results(state)

    def _phase(self, state: RunState, task: int, phase: int) -> None:
        name = {1: "policy training", 2: "task models", 3: "memory, evaluation"}[phase]
        self.on_event("phase_start", {"task": task, "phase": phase, "name": name})
        log.info("task %d/%d (%s), phase %d: %s", task + 1, len(self.sequence), self.sequence[task].name, phase, name)
        start = time.time()
        set_seed(_phase_seed(self.cfg.seed, task, phase))
        if phase == 1:
            self._phase1(state, task)
        elif phase == 2:
            stats = self.method.train_models(self._context(state, task, phase, progress=self._bar(self._model_budget(), f"task {task + 1} phase 2 (models)")))
            if stats:
                state.stitching.setdefault(self.sequence[task].name, {}).update(stats)
        else:
            self._phase3(state, task)
        state.timings[f"task{task}_phase{phase}_s"] = round(time.time() - start, 2)
        self.on_event("phase_end", {"task": task, "phase": phase, "name": name, "seconds": state.timings[f"task{task}_phase{phase}_s"]})
        log.info("task %d phase %d done in %.0f s", task + 1, phase, state.timings[f"task{task}_phase{phase}_s"])

    def _model_budget(self) -> int:
        m, b = self.cfg.mbts, self.cfg.baselines
        if getattr(self.method, "stitches", False):
            return m.dynamics.max_updates + m.value_updates + m.cvae_updates + m.gan_updates
        return 2 * b.generator_updates

    def _bar(self, total: int, desc: str):
        if not self.progress:
            return None
        from tqdm import tqdm

        bar = tqdm(total=total, desc=desc, leave=True, mininterval=1.0, unit="upd", dynamic_ncols=True)
        shown = [""]

        def update(n: int) -> None:
            if self._last_curve != shown[0]:  # the last learning-curve evaluation, beside the rate and time left
                shown[0] = self._last_curve
                bar.set_postfix_str(f"last eval: {shown[0]}", refresh=False)
            bar.update(n)
            if bar.n >= bar.total:
                bar.close()

        return update

    def _tensors(self, task: int, norm: Normalizer):
        d: TransitionArrays = self.data[task]
        dev = self.device
        return (tensor(norm(d.obs), dev), tensor(d.actions, dev), tensor(d.rewards, dev), tensor(norm(d.next_obs), dev),
                tensor(d.terminated, dev))

    def _context(self, state: RunState, task: int, phase: int, tensors: tuple | None = None, **extra: Any) -> TaskContext:
        """What the method's hooks see of ``task`` (its head exists from phase 1 on)."""
        assert state.policy is not None
        o, a, *_ = tensors or self._tensors(task, state.policy.normalizers[task])
        return TaskContext(task=task, n_tasks=len(self.sequence), steps=self.cfg.steps, batch_size=self.cfg.batch_size,
                           obs=o, actions=a, trajectories=self.trajectories[task],
                           generator=generator(self.device, _phase_seed(self.cfg.seed, task, 10 + phase)),
                           seed=_phase_seed(self.cfg.seed, task, phase), max_episode_steps=self.cfg.max_episode_steps,
                           device=self.device, tasks=self.sequence.tasks, **extra)

    def _teacher(self, task: int, progress: bool = False) -> Teacher | None:
        """μ_task: the shared cached teacher (sequential) or the one this run trained (joint); None when stopped."""
        cfg = self.cfg
        if cfg.schedule == "joint":
            model = TD3BC(self.obs_dim, self.act_dim, cfg.teacher, self.device)
            model.load_state_dict(torch.load(self.run_dir / "teachers" / f"task{task}.pt", map_location="cpu",
                                             weights_only=True))
            return Teacher(model, Normalizer.fit(self.data[task].obs), {})
        bar = self._bar(cfg.teacher_steps, f"task {task + 1} teacher μ") if progress else None
        return load_or_train(self.teacher_cache, self.data[task], self.sequence[task], cfg, bar, self.should_stop,
                             device=self.device)

    def _phase1(self, state: RunState, task: int) -> None:
        """Algorithm 1, Phase 1: the teacher μ_i on D_i and π by Eq. (13) (plus the method's terms).

        Sequential schedule: μ_i first (shared cache), then ``steps`` updates of π; joint:
        one TD3+BC update of μ_i before every update of π, as in Algorithm 1's loop.
        """
        cfg, policy, method = self.cfg, state.policy, self.method
        assert policy is not None and method is not None
        norm = Normalizer.fit(self.data[task].obs)
        previous = copy.deepcopy(policy).requires_grad_(False) if policy.tasks else None
        if str(task) not in policy.heads:
            policy.add_head(task, norm)
        joint = cfg.schedule == "joint"
        if joint:
            teacher = Teacher(TD3BC(self.obs_dim, self.act_dim, cfg.teacher, self.device), norm, {})
        else:
            loaded = self._teacher(task, progress=True)
            if loaded is None:
                self.stopped = True
                raise _Stop()
            teacher = loaded
            state.teachers[self.sequence[task].name] = teacher.info
        set_seed(_phase_seed(cfg.seed, task, 1))
        opt = torch.optim.Adam(policy.parameters(), lr=cfg.policy_lr, fused=True)
        o, a, r, o2, d = self._tensors(task, norm)
        lam = cfg.lambda_r if method.rehearsal else 0.0
        replay = ReplayBatches(state.buffers, policy, task) if lam > 0 else None
        gen = generator(self.device, _phase_seed(cfg.seed, task, 1))
        bar = self._bar(cfg.steps, f"task {task + 1} phase 1 (distil π)")
        offset = task * cfg.steps

        def update(train_teacher: bool) -> None:
            i = torch.randint(len(o), (cfg.batch_size,), generator=gen, device=self.device)
            if train_teacher:
                teacher.model.update(o[i], a[i], r[i], o2[i], d[i])
            loss = ((policy(o[i], task) - teacher.act_normalised(o[i])) ** 2).mean()  # Eq. (13), first term
            if replay is not None:
                loss = loss + lam * replay.loss(policy, cfg.batch_size, gen)  # Eq. (13), replay term
            loss = method.extra_loss(policy, ctx, loss)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            method.before_step(policy)
            opt.step()

        def distill(steps: int) -> None:
            for _ in range(steps):
                update(train_teacher=False)

        ctx = self._context(state, task, 1, tensors=(o, a), previous=previous, distill=distill, buffers=state.buffers)
        method.begin_task(policy, ctx)
        for step in range(1, cfg.steps + 1):
            if self.should_stop():
                self.stopped = True
                raise _Stop()
            update(train_teacher=joint)
            if bar is not None:
                bar(1)
            if step % cfg.eval_interval == 0 or step == cfg.steps:
                self._curve_point(state, offset + step, upto=task, start=previous)
        method.end_phase1(policy, ctx)
        if joint:
            (self.run_dir / "teachers").mkdir(parents=True, exist_ok=True)
            torch.save(on_host(teacher.model.state_dict()), self.run_dir / "teachers" / f"task{task}.pt")

    def _curve_point(self, state: RunState, global_step: int, upto: int, start: MultiHeadPolicy | None = None) -> None:
        """Fig. 2's points (every learned head's return) and the forgetting diagnostics beside them.

        Diagnostics per old head j with a buffer: the mean squared error of π_j on B_j's
        targets; and, when ``start`` (π at the start of the task) is given, the relative
        distance the shared trunk has moved since then, ||θ − θ_start|| / ||θ_start||.
        """
        policy = state.policy
        assert policy is not None
        point: dict[str, Any] = {"step": global_step}
        for j in range(upto + 1):
            act = policy.numpy_head(j)
            ret = float(np.mean(episode_returns(act, self.sequence[j], self.cfg.eval_episodes,
                                                self.cfg.seed * 1000, self.cfg.max_episode_steps)))
            state.curves.setdefault(self.sequence[j].name, []).append((global_step, ret))
            if j in state.buffers and j < upto:
                obs, targets = state.buffers[j]
                point[f"buffer_mse_{j}"] = float(np.mean((act(obs) - targets) ** 2))
        if start is not None:
            point["trunk_drift"] = relative_drift(start.trunk, policy.trunk)
        state.diagnostics.append(point)
        self.on_event("curve", {"step": global_step, "tasks": upto + 1})
        self._last_curve = ", ".join(f"{self.sequence[j].name} {state.curves[self.sequence[j].name][-1][1]:.0f}"
                                     for j in range(upto + 1))

    def _phase3(self, state: RunState, task: int) -> None:
        """Algorithm 1, Phase 3: the method's memory of the task (SS-RL: stitch, select B_i), then evaluation."""
        assert state.policy is not None and self.method is not None
        pool, chosen, stats = self.method.build_memory(state.policy, self._context(state, task, 3))
        if stats:
            state.stitching.setdefault(self.sequence[task].name, {}).update(stats)
        if chosen:
            obs = np.concatenate([pool[c].obs for c in chosen])
            if self.cfg.replay_target == "teacher":  # B_i's targets: μ_i on the stored states (OER's DBC)
                teacher = self._teacher(task)
                assert teacher is not None
                targets = teacher.act_raw(obs)
            else:  # the stored data (or CVAE) actions
                targets = np.concatenate([pool[c].actions for c in chosen])
            state.buffers[task] = (obs, targets.astype(np.float32))
        self._evaluate_row(state, task)

    def _evaluate_row(self, state: RunState, task: int) -> None:
        assert state.policy is not None
        row: list[float | None] = [None] * len(self.sequence)
        episodes: list[list[float] | None] = [None] * len(self.sequence)
        for j in range(task + 1):
            episodes[j] = [float(r) for r in episode_returns(state.policy.numpy_head(j), self.sequence[j],
                                                              self.cfg.eval_episodes, self.cfg.seed * 1000,
                                                              self.cfg.max_episode_steps)]
            row[j] = float(np.mean(episodes[j]))
        for rows in (state.matrix, state.episodes):
            while len(rows) <= task:
                rows.append([None] * len(self.sequence))
        state.matrix[task] = row
        state.episodes[task] = episodes
        self.on_event("evaluation", {"task": task, "row": row})
        log.info("evaluation after task %d: %s", task + 1,
                 ", ".join(f"{self.sequence[j].name} {v:.1f}" for j, v in enumerate(row) if v is not None))

    def _multitask(self, state: RunState) -> None:
        """Upper bound: every head of π distilled together from all tasks' teachers on all data.

        Sequential schedule: the shared cached teachers; joint: the teachers trained in the
        same loop, round robin, one update each per π update.
        """
        cfg, policy = self.cfg, state.policy
        assert policy is not None
        n = len(self.sequence)
        norms = [Normalizer.fit(d.obs) for d in self.data]
        joint = cfg.schedule == "joint"
        if joint:
            set_seed(_phase_seed(cfg.seed, 0, 1))
            teachers = [TD3BC(self.obs_dim, self.act_dim, cfg.teacher, self.device) for _ in range(n)]
        else:
            loaded = [self._teacher(j, progress=True) for j in range(n)]
            if any(t is None for t in loaded):
                self.stopped = True
                return
            teachers = [t.model for t in loaded if t is not None]
            state.teachers = {self.sequence[j].name: t.info for j, t in enumerate(loaded) if t is not None}
            set_seed(_phase_seed(cfg.seed, 0, 1))
        for j in range(n):
            policy.add_head(j, norms[j])
        data = [self._tensors(j, norms[j]) for j in range(n)]
        opt = torch.optim.Adam(policy.parameters(), lr=cfg.policy_lr, fused=True)
        gen = generator(self.device, _phase_seed(cfg.seed, 0, 1))
        total = cfg.steps * n
        bar = self._bar(total, "multitask")
        start = time.time()
        self.on_event("phase_start", {"task": n - 1, "phase": 1, "name": "multitask training"})
        for step in range(1, total + 1):
            if self.should_stop():
                self.stopped = True
                return
            if joint:
                k = (step - 1) % n  # round robin: every teacher gets `steps` updates
                o, a, r, o2, d = data[k]
                i = torch.randint(len(o), (cfg.batch_size,), generator=gen, device=self.device)
                teachers[k].update(o[i], a[i], r[i], o2[i], d[i])
            loss = torch.zeros((), device=self.device)
            for j, (o, *_rest) in enumerate(data):
                i = torch.randint(len(o), (cfg.batch_size,), generator=gen, device=self.device)
                loss = loss + ((policy(o[i], j) - teachers[j].act(o[i])) ** 2).mean() / n
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if bar is not None:
                bar(1)
            if step % cfg.eval_interval == 0 or step == total:
                self._curve_point(state, step, upto=n - 1)
        state.task, state.phase = n - 1, 3
        state.matrix = [[None] * n for _ in range(n)]
        state.episodes = [[None] * n for _ in range(n)]
        self._evaluate_row(state, n - 1)
        state.timings["multitask_s"] = round(time.time() - start, 2)
        self._save(state)

    def _write_results(self, state: RunState) -> dict[str, Any]:
        names = [t.name for t in self.sequence.tasks]
        per, bwt = per_bwt(state.matrix)
        if self.cfg.method == "multitask":
            bwt = None
        floor = task_floors(list(self.sequence.tasks), self.data, self.cfg.seed, self.cfg.eval_episodes,
                            self.cfg.max_episode_steps)
        floors = {k: float(np.mean([f[k] for f in floor])) for k in floor[0]}
        if len(state.teachers) == len(self.sequence):
            floors["teachers on their own tasks"] = float(np.mean([t["return"] for t in state.teachers.values()]))
        results = {"method": self.cfg.method, "family": self.sequence.family, "sequence": self.sequence.to_dict(),
                   "floors": floors, "task_floors": floor,
                   "matrix": state.matrix, "episodes": state.episodes, "PER": per, "BWT": bwt, "curves": state.curves,
                   "stitching": state.stitching, "timings": state.timings, "teachers": state.teachers,
                   "diagnostics": state.diagnostics, "device": describe(self.device),
                   "config": self.cfg.to_dict()}
        (self.run_dir / "results.json").write_text(json.dumps(results, indent=2) + "\n")
        beside = ", ".join(f"{k} {v:.1f}" for k, v in floors.items())
        md = [f"# {self.cfg.method} on {self.sequence.family} ({self.bags})\n\n",
              f"**PER {per:.1f}**, BWT {'–' if bwt is None else f'{bwt:.1f}'}; beside it, as the same mean over "
              f"tasks: {beside}.\n\n",
              "a[i][j]: mean return on task j after training through task i\n", matrix_markdown(state.matrix, names)]
        if any("events" in v for v in state.stitching.values()):
            md.append("\n| task | stitching events | trajectories replaced | mean return D | mean return D̂ |\n|---|---:|---:|---:|---:|\n")
            md += [f"| {k} | {v['events']} | {v['replaced']} / {v['trajectories']} | {v['return_D']:.1f} | {v['return_D_hat']:.1f} |\n"
                   for k, v in state.stitching.items() if "events" in v]
        (self.run_dir / "results.md").write_text("".join(md))
        boundaries = [self.cfg.steps * (i + 1) for i in range(len(self.sequence) - 1)] if self.cfg.method != "multitask" else []
        plot_curves(state.curves, boundaries, self.run_dir / "curves.png", f"{self.cfg.method}, {self.sequence.family}")
        self.on_event("done", {"PER": per, "BWT": bwt, "run_dir": str(self.run_dir)})
        return results


class _Stop(Exception):
    """Raised inside a phase when a stop was requested."""
