"""Offline datasets M-R and M as slices of one online SAC run per task (SBX, JAX).

For each task, SAC (``sbx-rl``; or CrossQ, SAC without target networks and with batch
normalisation, with ``algorithm="crossq"``, which the bench scale uses for ant-dir) trains
online for ``sac_steps`` environment steps; the first ``learning_starts`` steps are uniform
random (the warm-up). Every
``eval_interval`` steps the deterministic policy is evaluated and its parameters kept.
When the run is over (:func:`medium_slice`):

    reference R_ref   = the best evaluation the run reached (a return a policy achieved),
    base R_0          = R_random, or max(R_random, R_zero) with ``medium_base="floor"``,
    medium threshold  = R_0 + (R_ref - R_0) * medium_fraction   (1/3),
    t_m               = the step of the first evaluation at or above the threshold,

A run whose reference does not beat R_0 has no medium policy, and its task is refused
(a larger ``sac_steps`` is needed).

* **M-R** (medium-replay) = every transition of the run from its first step to
  ``max(t_m, mr_floor)`` (the online buffer until the policy first reached medium, never
  fewer than ``mr_floor`` transitions);
* **M** (medium) = ``m_transitions`` steps of the policy of step t_m, stochastic actions.

Every file records, for its task: the returns of uniform-random actions, zero actions,
the reference, the threshold and the medium policy, the data's episode returns and
the warm-up share (``ssrl inspect`` prints them).

A run longer than one sitting finishes in parts: every ``checkpoint_every`` evaluations
the SAC run is saved (:mod:`ssrl_core.collect_state`), and the next ``collect`` of the
task resumes it.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import multiprocessing as mp
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from ssrl_core.bag import BagWriter, is_complete, read_info
from ssrl_core.collect_state import RunState, load_run, save_run, state_dir
from ssrl_core.config import CollectConfig
from ssrl_core.data import Transition
from ssrl_core.envs import TaskEnv
from ssrl_core.evaluate import episode_returns
from ssrl_core.tasks import TaskSequence, TaskSpec, sample_sequence

log = logging.getLogger(__name__)

QUALITIES = ("mr", "m")


def bag_path(out: str | Path, family: str, quality: str, task_index: int) -> Path:
    """Where a task's dataset of one quality lives: ``<out>/<family>/<quality>/task-<i>.mcap``."""
    if quality not in QUALITIES:
        raise ValueError(f"unknown quality {quality!r}; expected one of {QUALITIES}")
    return Path(out) / family / quality / f"task-{task_index}.mcap"


@dataclass(frozen=True)
class MediumSlice:
    """Where medium lies in one SAC run (see the module docstring)."""

    reference: float
    """R_ref: the best evaluation return of the run."""
    threshold: float
    """R_0 + (R_ref - R_0) * medium_fraction."""
    medium_step: int
    """t_m: step of the first evaluation at or above the threshold."""
    medium_return: float
    """That evaluation's return (the medium policy's)."""
    mr_end: int
    """M-R holds the run's transitions [0, mr_end) = [0, max(t_m, floor))."""


def medium_slice(evals: list[tuple[int, float]], base_return: float, fraction: float, floor: int) -> MediumSlice:
    """The medium rule on a run's ``(step, return)`` evaluations, in step order; ``base_return`` is R_0."""
    if not evals:
        raise ValueError("a run without evaluations has no medium policy")
    reference = max(r for _, r in evals)
    if reference <= base_return:
        raise ValueError(f"the best SAC evaluation ({reference:.1f}) does not beat the medium base ({base_return:.1f}): "
                         "no medium policy; raise sac_steps")
    threshold = base_return + (reference - base_return) * fraction
    step, ret = next((s, r) for s, r in evals if r >= threshold)
    return MediumSlice(reference, threshold, step, ret, max(step, floor))


class _Recorder(gym.Wrapper):
    """Keeps every step of the wrapped :class:`TaskEnv` in memory (the online buffer)."""

    def __init__(self, env: TaskEnv):
        super().__init__(env)
        self.episode = -1
        self.steps: list[Transition] = []
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.episode += 1
        self._obs = np.asarray(obs, dtype=np.float64).copy()
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("step called before reset")
        action = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        obs, reward, terminated, truncated, info = self.env.step(action)
        nxt = np.asarray(obs, dtype=np.float64).copy()
        self.steps.append(Transition(self._obs, action, float(reward), nxt, terminated, truncated,
                                     self.env.task.index, self.episode, self.env.elapsed_steps - 1))
        self._obs = nxt
        return obs, reward, terminated, truncated, info


def floor_returns(env: TaskEnv, episodes: int, seed: int) -> tuple[float, float]:
    """Mean returns of uniform-random and of zero actions on ``env``'s task and horizon (reset seeds
    ``seed + 10000 + k``, :func:`ssrl_core.evaluate.episode_returns`)."""
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape

    def returns(act: Callable[[np.ndarray], np.ndarray]) -> float:
        return float(np.mean(episode_returns(act, env.task, episodes, seed + 10_000, env.max_episode_steps)))

    random_return = returns(lambda _o: rng.uniform(-1, 1, shape))
    zero_return = returns(lambda _o: np.zeros(shape))
    return random_return, zero_return


def episode_stats(steps: list[Transition]) -> dict[str, Any]:
    """Count, mean, max and min of the whole episodes' returns among ``steps``, with the partial last one dropped."""
    returns, ret = [], 0.0
    for t in steps:
        ret += t.reward
        if t.terminated or t.truncated:
            returns.append(ret)
            ret = 0.0
    if not returns:
        return {"count": 0, "mean": None, "max": None, "min": None}
    return {"count": len(returns), "mean": float(np.mean(returns)), "max": float(np.max(returns)), "min": float(np.min(returns))}


def _write(path: Path, meta: dict[str, str], steps: list[Transition], dt: float, float32: bool) -> int:
    writer = BagWriter(path, meta, overwrite=True)  # only called for a task being (re)done
    dt_ns = int(round(dt * 1e9))
    try:
        for k, t in enumerate(steps):
            writer.write_transition(t, k * dt_ns, float32=float32)
    except BaseException:
        writer.abort()
        raise
    writer.close({"n_episodes": len({t.episode for t in steps})})
    return writer.n_transitions


ONLINE_KWARGS: dict[str, dict[str, Any]] = {
    "sac": {},
    "crossq": {"policy_kwargs": {"net_arch": {"pi": [256, 256], "qf": [256, 256]}}},
}
"""Settings of each online learner beyond SBX's defaults. CrossQ's own 2048-wide critics ran
10 env steps/s on one CPU thread against 75 with 256×256 (ant-dir, measured): the narrow critics."""


def online_learner(algorithm: str) -> Any:
    """The SBX class of ``algorithm`` (``sac`` or ``crossq``)."""
    import sbx

    return {"sac": sbx.SAC, "crossq": sbx.CrossQ}[algorithm]


def actor_snapshot(actor_state: Any) -> Any:
    """The actor's parameters, with CrossQ's batch-norm statistics when it has them (immutable pytrees: a
    reference is a snapshot)."""
    stats = getattr(actor_state, "batch_stats", None)
    return actor_state.params if stats is None else {"params": actor_state.params, "batch_stats": stats}


def restore_actor(actor_state: Any, snapshot: Any) -> Any:
    """``actor_state`` with the parameters (and batch-norm statistics) of :func:`actor_snapshot`."""
    if getattr(actor_state, "batch_stats", None) is None:
        return actor_state.replace(params=snapshot)
    return actor_state.replace(params=snapshot["params"], batch_stats=snapshot["batch_stats"])


def collect_task(cfg: CollectConfig, sequence: TaskSequence, task: TaskSpec, out: str | Path,
                 checkpoint_every: int = 0) -> dict[str, Any]:
    """Collect M-R and M of one task; returns the collection record (also in both files).

    With ``checkpoint_every`` > 0 the SAC run is saved every that many evaluations, and a
    saved run of the same settings is resumed instead of starting over."""
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    seed = cfg.seed * 1000 + task.index
    start = time.time()
    eval_env = TaskEnv(cfg.family, task, cfg.max_episode_steps)
    act_shape = eval_env.action_space.shape
    random_return, zero_return = floor_returns(eval_env, cfg.eval_episodes, seed)
    env = _Recorder(TaskEnv(cfg.family, task, cfg.max_episode_steps))
    evals: list[tuple[int, float]] = []
    snapshots: dict[int, Any] = {}
    folder = state_dir(out, cfg.family, task.index)
    settings = {"collector": dataclasses.asdict(cfg), "task": task.to_dict()}
    saved = load_run(folder, settings) if checkpoint_every > 0 else None
    done_before, wall_before, resumed_at = 0, 0.0, []
    if saved is not None:
        run, model_file, buffer_file = saved
        evals, snapshots, env.steps, env.episode = list(run.evals), dict(run.snapshots), run.steps, run.episode
        done_before, wall_before, resumed_at = run.num_timesteps, run.wall_s, run.resumed_at + [run.num_timesteps]
        log.info("%s: resuming the saved online run at step %d of %d (%s)", task.name, done_before, cfg.sac_steps, folder)

    class _Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n % cfg.eval_interval == 0 and n >= cfg.learning_starts:
                policy = self.model.policy
                ret = float(np.mean(episode_returns(lambda o: policy.predict(o, deterministic=True)[0], task,
                                                    cfg.eval_episodes, seed + 20_000, cfg.max_episode_steps)))
                evals.append((n, ret))
                snapshots[n] = actor_snapshot(policy.actor_state)
                rate = (n - done_before) / (time.time() - start)
                log.info("%s: %d/%d online steps, %.0f steps/s, eval %.1f (best %.1f), %.1f min left", task.name, n,
                         cfg.sac_steps, rate, ret, max(r for _, r in evals), (cfg.sac_steps - n) / rate / 60)
                if checkpoint_every > 0 and len(evals) % checkpoint_every == 0 and n < cfg.sac_steps:
                    save_run(folder, self.model, RunState(settings, n, evals, snapshots, env.steps, env.episode,
                                                          wall_before + time.time() - start, resumed_at))
            return True

    algo = online_learner(cfg.algorithm)
    if saved is None:
        model = algo("MlpPolicy", env, seed=seed, learning_starts=cfg.learning_starts, buffer_size=cfg.sac_steps,
                     verbose=0, **ONLINE_KWARGS[cfg.algorithm])
    else:
        model = algo.load(model_file, env=env)
        model.load_replay_buffer(buffer_file)
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3-<time> folder left in the temp directory
    model.learn(total_timesteps=cfg.sac_steps - done_before, callback=_Evaluate(), reset_num_timesteps=saved is None)
    sac_wall = wall_before + time.time() - start
    base = max(random_return, zero_return) if cfg.medium_base == "floor" else random_return
    try:
        sl = medium_slice(evals, base, cfg.medium_fraction, cfg.mr_floor)
    except ValueError as exc:
        raise ValueError(f"{task.name}: {exc}") from None
    mr_steps = env.steps[: sl.mr_end]

    model.policy.actor_state = restore_actor(model.policy.actor_state, snapshots[sl.medium_step])
    m_env = _Recorder(TaskEnv(cfg.family, task, cfg.max_episode_steps))
    obs, _ = m_env.reset(seed=seed + 30_000)
    for _ in range(cfg.m_transitions):
        obs, _, term, trunc, _ = m_env.step(model.predict(obs, deterministic=False)[0])
        if term or trunc:
            obs, _ = m_env.reset()

    record = {
        "task": task.name, "random_return": random_return, "zero_return": zero_return, "medium_base": base,
        "reference_return": sl.reference, "medium_threshold": sl.threshold, "medium_step": sl.medium_step,
        "medium_policy_return": sl.medium_return, "evaluations": evals, "sac_steps": cfg.sac_steps,
        "sac_wall_s": round(sac_wall, 1), "resumed_at": resumed_at, "warmup_share_mr": cfg.learning_starts / len(mr_steps),
        "mr_transitions": len(mr_steps), "m_transitions": len(m_env.steps),
        "mr_episodes": episode_stats(mr_steps), "m_episodes": episode_stats(m_env.steps),
    }
    meta = {
        "family": cfg.family, "task": json.dumps(task.to_dict()), "sequence": sequence.to_json(),
        "obs_dim": str(eval_env.observation_space.shape[0]), "act_dim": str(act_shape[0]), "dt": repr(eval_env.dt),
        "max_episode_steps": str(cfg.max_episode_steps), "collector": json.dumps(dataclasses.asdict(cfg), sort_keys=True),
        "collection": json.dumps(record),
        **{k: repr(record[k]) for k in ("random_return", "zero_return", "reference_return", "medium_threshold",
                                         "medium_policy_return")},
    }
    paths = {q: bag_path(out, cfg.family, q, task.index) for q in QUALITIES}
    _write(paths["mr"], {**meta, "quality": "mr"}, mr_steps, eval_env.dt, cfg.float32)
    _write(paths["m"], {**meta, "quality": "m"}, m_env.steps, eval_env.dt, cfg.float32)
    if folder.exists():
        shutil.rmtree(folder)  # the task is done; its saved run is not needed any more
    record["wall_s"] = round(wall_before + time.time() - start, 1)
    log.info("collected %s in %.0f s: reference %.1f, threshold %.1f reached at step %d, M-R %d transitions "
             "(best episode %s), M policy %.1f", task.name, record["wall_s"], sl.reference, sl.threshold,
             sl.medium_step, len(mr_steps), record["mr_episodes"]["max"], sl.medium_return)
    return record


def _done(cfg: CollectConfig, out: str | Path, task: TaskSpec) -> bool:
    paths = [bag_path(out, cfg.family, q, task.index) for q in QUALITIES]
    if not all(p.exists() and is_complete(p) for p in paths):
        return False
    for p in paths:
        recorded = json.loads(read_info(p).dataset.get("collector", "{}"))
        # a setting added after the file was written counts as its default, the value it had before it existed
        added = {k: v for k, v in dataclasses.asdict(CollectConfig(family=cfg.family)).items() if k not in recorded}
        if {**added, **recorded} != dataclasses.asdict(cfg):
            raise ValueError(f"{p} was collected with other settings {recorded}; choose another output folder")
    return True


def _worker(args: tuple[CollectConfig, TaskSequence, TaskSpec, str, int]) -> dict[str, Any]:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    return collect_task(*args)


def collect(cfgs: CollectConfig | list[CollectConfig], out: str | Path, jobs: int = 2,
            only: tuple[int, ...] | None = None, checkpoint_every: int = 0) -> list[dict[str, Any]]:
    """Collect every task of each config's seeded sequence, ``jobs`` tasks at a time; resumes per task.

    With ``checkpoint_every`` > 0 each task's SAC run is saved every that many evaluations
    and resumed from there by the next call (:mod:`ssrl_core.collect_state`).

    Writes ``<out>/<family>/sequence.json`` and the M-R/M files of each task; a task
    whose two files are already complete (with the same settings) is skipped. Tasks of
    several families share one pool of ``jobs`` processes, in the order given.
    """
    todo = []
    for cfg in [cfgs] if isinstance(cfgs, CollectConfig) else cfgs:
        cfg.validate()
        sequence = sample_sequence(cfg.family, cfg.seed, cfg.n_tasks)
        family_dir = Path(out) / cfg.family
        family_dir.mkdir(parents=True, exist_ok=True)
        seq_file = family_dir / "sequence.json"
        if seq_file.exists() and TaskSequence.load(seq_file) != sequence:
            raise ValueError(f"{seq_file} holds another task sequence; choose another output folder")
        sequence.save(seq_file)
        todo += [(cfg, sequence, t, str(out), checkpoint_every) for t in sequence.tasks
                 if (only is None or t.index in only) and not _done(cfg, out, t)]
    log.info("collecting %d task(s) with %d job(s)", len(todo), jobs)
    if jobs <= 1 or len(todo) <= 1:
        return [collect_task(*a) for a in todo]
    pool = mp.get_context("spawn").Pool(min(jobs, len(todo)), maxtasksperchild=1)
    try:
        records = list(pool.imap_unordered(_worker, todo))
        pool.close()  # workers end by themselves: nothing of theirs (semaphores) is left for the resource tracker
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()
    return records


__all__ = ["CollectConfig", "MediumSlice", "bag_path", "collect", "collect_task", "medium_slice"]
