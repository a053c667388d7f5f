"""Offline evaluation: roll a policy head out in MuJoCo on its task (seeded episodes)."""

from __future__ import annotations

from typing import Callable

import numpy as np

from ssrl_core.envs import TaskEnv
from ssrl_core.tasks import TaskSpec


def episode_returns(act: Callable[[np.ndarray], np.ndarray], task: TaskSpec, episodes: int, seed: int,
                    max_episode_steps: int = 1000) -> list[float]:
    """Returns of ``episodes`` episodes; episode k resets with ``seed + k`` (as :class:`~ssrl_core.sim.Simulator`)."""
    env = TaskEnv(task.family, task, max_episode_steps)
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, done = 0.0, False
        while not done:
            action = act(obs)
            if not np.all(np.isfinite(action)):
                raise ValueError(f"policy produced a non-finite action on {task.name}: {action}")
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            done = terminated or truncated
        out.append(total)
    env.close()
    return out
