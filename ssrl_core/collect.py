"""Offline dataset collection with online SAC (stable-baselines3), per task of a sequence.

For each task, SAC trains online; every environment step it takes is recorded. When
the deterministic policy's evaluation return reaches *medium*,

    medium threshold = R_random + (R_expert - R_random) / 3,

(R_random: mean return of uniform random actions, measured; R_expert: the family's
reference return of SAC trained long, :data:`EXPERT_RETURN`), training stops and:

* **M-R** (medium-replay) = every transition SAC collected up to that point;
* **M** (medium) = rollouts of that medium policy (stochastic actions).

If the step budget runs out first, the data is written all the same and the files'
metadata say ``medium_reached: false`` with the return reached.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import multiprocessing as mp
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ssrl_core.bag import BagWriter, is_complete, read_info
from ssrl_core.data import Transition
from ssrl_core.envs import TaskEnv
from ssrl_core.tasks import TaskSequence, TaskSpec, check_family, sample_sequence

log = logging.getLogger(__name__)

EXPERT_RETURN = {"cheetah-vel": 0.0, "ant-dir": 3000.0, "walker-dir": 4000.0}
"""Reference return of a long-trained SAC per family: cheetah-vel's reward is at most 0
(perfect tracking with zero control); ant-dir and walker-dir use typical 1M-step SAC
returns of Ant-v5 / Walker2d-v5."""

QUALITIES = ("mr", "m")


@dataclass(frozen=True)
class CollectConfig:
    """Settings of one collection run (saved in every file's metadata)."""

    family: str = "cheetah-vel"
    """Task family: ant-dir, cheetah-vel or walker-dir."""
    seed: int = 0
    """Seed of the task sequence, SAC and the environments."""
    n_tasks: int = 5
    """Length of the task sequence."""
    max_steps: int = 20_000
    """SAC environment-step budget per task (M-R holds at most this many transitions)."""
    learning_starts: int = 1_000
    """Uniform-random steps before SAC starts learning."""
    eval_interval: int = 2_000
    """Environment steps between evaluations of the policy."""
    eval_episodes: int = 2
    """Episodes per evaluation (and for the random-policy return)."""
    m_transitions: int = 3_000
    """Transitions of the M dataset, rolled out with the medium policy."""
    max_episode_steps: int = 1_000
    """Episode horizon."""
    medium_fraction: float = 1.0 / 3.0
    """Fraction of the random-to-expert gap that defines medium."""

    @staticmethod
    def for_scale(scale: str, **overrides: Any) -> "CollectConfig":
        """Config of a named scale: ``smoke`` (seconds), ``bench`` (minutes per task), ``paper``."""
        presets = {
            "smoke": dict(max_steps=400, learning_starts=100, eval_interval=200, eval_episodes=1, m_transitions=200, max_episode_steps=100),
            "bench": dict(),
            "paper": dict(max_steps=300_000, learning_starts=10_000, eval_interval=5_000, eval_episodes=5, m_transitions=100_000),
        }
        if scale not in presets:
            raise ValueError(f"unknown scale {scale!r}; expected one of {', '.join(presets)}")
        return dataclasses.replace(CollectConfig(), **{**presets[scale], **overrides})

    def validate(self) -> "CollectConfig":
        """Raise ValueError for settings that cannot work."""
        check_family(self.family)
        for name in ("n_tasks", "max_steps", "eval_interval", "eval_episodes", "m_transitions", "max_episode_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 < self.medium_fraction <= 1.0:
            raise ValueError(f"medium_fraction must be in (0, 1], got {self.medium_fraction}")
        return self


def bag_path(out: str | Path, family: str, quality: str, task_index: int) -> Path:
    """Where a task's dataset of one quality lives: ``<out>/<family>/<quality>/task-<i>.mcap``."""
    if quality not in QUALITIES:
        raise ValueError(f"unknown quality {quality!r}; expected one of {QUALITIES}")
    return Path(out) / family / quality / f"task-{task_index}.mcap"


class RecordingEnv(gym.Wrapper):
    """Writes every step of the wrapped :class:`TaskEnv` to a :class:`BagWriter`."""

    def __init__(self, env: TaskEnv, writer: BagWriter):
        super().__init__(env)
        self.writer = writer
        self.episode = -1
        self._obs: np.ndarray | None = None
        self._t = 0
        self._dt_ns = int(round(env.dt * 1e9))
        self.returns: list[float] = []
        self._ret = 0.0

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.episode += 1
        self._obs = np.asarray(obs, dtype=np.float64).copy()
        self._ret = 0.0
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("RecordingEnv.step called before reset")
        action = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.writer.write_transition(
            Transition(self._obs, action, float(reward), np.asarray(obs, dtype=np.float64).copy(), terminated, truncated,
                       self.env.task.index, self.episode, self.env.elapsed_steps - 1),
            self._t * self._dt_ns,
        )
        self._t += 1
        self._ret += float(reward)
        if terminated or truncated:
            self.returns.append(self._ret)
        self._obs = np.asarray(obs, dtype=np.float64).copy()
        return obs, reward, terminated, truncated, info


def _evaluate(env: TaskEnv, act, episodes: int, seed: int) -> float:
    returns = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        done, ret = False, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(act(obs))
            ret += r
            done = term or trunc
        returns.append(ret)
    return float(np.mean(returns))


def collect_task(cfg: CollectConfig, sequence: TaskSequence, task: TaskSpec, out: str | Path, position: int = 0) -> dict[str, Any]:
    """Collect M-R and M of one task; returns the collection record (also in the files)."""
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    torch.set_num_threads(1)
    seed = cfg.seed * 1000 + task.index
    paths = {q: bag_path(out, cfg.family, q, task.index) for q in QUALITIES}
    start = time.time()
    eval_env = TaskEnv(cfg.family, task, cfg.max_episode_steps)
    rng = np.random.default_rng(seed)
    random_return = _evaluate(eval_env, lambda _o: rng.uniform(-1, 1, eval_env.action_space.shape), cfg.eval_episodes, seed + 10_000)
    expert = EXPERT_RETURN[cfg.family]
    threshold = random_return + (expert - random_return) * cfg.medium_fraction
    meta = {
        "family": cfg.family,
        "task": json.dumps(task.to_dict()),
        "sequence": sequence.to_json(),
        "obs_dim": str(eval_env.observation_space.shape[0]),
        "act_dim": str(eval_env.action_space.shape[0]),
        "dt": repr(eval_env.dt),
        "max_episode_steps": str(cfg.max_episode_steps),
        "collector": json.dumps(dataclasses.asdict(cfg), sort_keys=True),
        "random_return": repr(random_return),
        "expert_return": repr(expert),
        "medium_threshold": repr(threshold),
    }
    mr_writer = BagWriter(paths["mr"], {**meta, "quality": "mr"})
    env = RecordingEnv(TaskEnv(cfg.family, task, cfg.max_episode_steps), mr_writer)
    bar = tqdm(total=cfg.max_steps, desc=f"{task.name} SAC", position=position, leave=False, mininterval=2.0)
    state = {"eval": float("-inf"), "reached": False, "steps": 0}

    class _Medium(BaseCallback):
        def _on_step(self) -> bool:
            bar.update(1)
            state["steps"] = self.num_timesteps
            if self.num_timesteps % cfg.eval_interval == 0 and self.num_timesteps >= cfg.learning_starts:
                state["eval"] = _evaluate(eval_env, lambda o: self.model.predict(o, deterministic=True)[0], cfg.eval_episodes, seed + 20_000)
                bar.set_postfix(eval=f"{state['eval']:.0f}", goal=f"{threshold:.0f}")
                if state["eval"] >= threshold:
                    state["reached"] = True
                    return False
            return True

    try:
        model = SAC("MlpPolicy", env, seed=seed, learning_starts=cfg.learning_starts, buffer_size=cfg.max_steps,
                    device="cpu", verbose=0)
        model.learn(total_timesteps=cfg.max_steps, callback=_Medium())
        if not state["reached"]:
            state["eval"] = _evaluate(eval_env, lambda o: model.predict(o, deterministic=True)[0], cfg.eval_episodes, seed + 20_000)
    except BaseException:
        mr_writer.abort()
        bar.close()
        raise
    bar.close()
    sac_wall = time.time() - start
    record = {"medium_reached": state["reached"], "policy_return": state["eval"], "sac_steps": state["steps"],
              "sac_wall_s": round(sac_wall, 1)}
    mr_writer.close({**record, "episode_returns": env.returns})

    m_writer = BagWriter(paths["m"], {**meta, "quality": "m"})
    m_env = RecordingEnv(TaskEnv(cfg.family, task, cfg.max_episode_steps), m_writer)
    try:
        obs, _ = m_env.reset(seed=seed + 30_000)
        for _ in range(cfg.m_transitions):
            obs, _, term, trunc, _ = m_env.step(model.predict(obs, deterministic=False)[0])
            if term or trunc:
                obs, _ = m_env.reset()
    except BaseException:
        m_writer.abort()
        raise
    m_writer.close({**record, "episode_returns": m_env.returns})
    record.update(task=task.name, threshold=threshold, random_return=random_return, wall_s=round(time.time() - start, 1),
                  mr_transitions=mr_writer.n_transitions, m_transitions=m_writer.n_transitions)
    log.info("collected %s: %s", task.describe(), record)
    return record


def _done(cfg: CollectConfig, out: str | Path, task: TaskSpec) -> bool:
    paths = [bag_path(out, cfg.family, q, task.index) for q in QUALITIES]
    if not all(p.exists() and is_complete(p) for p in paths):
        return False
    for p in paths:
        recorded = json.loads(read_info(p).dataset.get("collector", "{}"))
        if recorded != dataclasses.asdict(cfg):
            raise ValueError(f"{p} was collected with other settings {recorded}; choose another output folder")
    return True


def _worker(args: tuple[CollectConfig, TaskSequence, TaskSpec, str, int]) -> dict[str, Any]:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    return collect_task(*args)


def collect(cfg: CollectConfig, out: str | Path, jobs: int = 2, only: tuple[int, ...] | None = None) -> list[dict[str, Any]]:
    """Collect every task of the seeded sequence, ``jobs`` tasks at a time; resumes per task.

    Writes ``<out>/<family>/sequence.json`` and the M-R/M files of each task; a task
    whose two files are already complete (with the same settings) is skipped.
    """
    cfg.validate()
    sequence = sample_sequence(cfg.family, cfg.seed, cfg.n_tasks)
    family_dir = Path(out) / cfg.family
    family_dir.mkdir(parents=True, exist_ok=True)
    seq_file = family_dir / "sequence.json"
    if seq_file.exists() and TaskSequence.load(seq_file) != sequence:
        raise ValueError(f"{seq_file} holds another task sequence; choose another output folder")
    sequence.save(seq_file)
    todo = [t for t in sequence.tasks if (only is None or t.index in only) and not _done(cfg, out, t)]
    log.info("collecting %d of %d %s tasks with %d job(s)", len(todo), len(sequence), cfg.family, jobs)
    args = [(cfg, sequence, t, str(out), k % max(jobs, 1)) for k, t in enumerate(todo)]
    if jobs <= 1 or len(todo) <= 1:
        return [collect_task(*a) for a in args]
    with mp.get_context("spawn").Pool(min(jobs, len(todo))) as pool:
        return list(pool.imap(_worker, args))
