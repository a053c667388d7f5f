"""Offline evaluation: roll a policy head out in MuJoCo on its task (seeded episodes)."""

from __future__ import annotations

from typing import Callable

import numpy as np

from ssrl_core.envs import TaskEnv
from ssrl_core.tasks import TaskSpec


def episode_records(act: Callable[[np.ndarray], np.ndarray], task: TaskSpec, episodes: int, seed: int,
                    max_episode_steps: int = 1000, visited: list[np.ndarray] | None = None) -> list[tuple[float, int, bool]]:
    """(return, steps, fell) of ``episodes`` episodes; episode k resets with ``seed + k`` (as the Simulator).

    ``fell``: the environment terminated the episode before its time limit. ``visited``, when given, receives every
    state the policy acted on, in order."""
    env = TaskEnv(task.family, task, max_episode_steps)
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, steps, terminated, truncated = 0.0, 0, False, False
        while not (terminated or truncated):
            if visited is not None:
                visited.append(np.asarray(obs, dtype=np.float32))
            action = act(obs)
            if not np.all(np.isfinite(action)):
                raise ValueError(f"policy produced a non-finite action on {task.name}: {action}")
            obs, reward, terminated, truncated, _ = env.step(action)
            total += reward
            steps += 1
        out.append((total, steps, bool(terminated)))
    env.close()
    return out


def visited_states(act: Callable[[np.ndarray], np.ndarray], task: TaskSpec, n: int, seed: int,
                   max_episode_steps: int = 1000) -> np.ndarray:
    """The first ``n`` raw states ``act`` acts on in MuJoCo on ``task``, over as many episodes as that takes (episode k
    resets with ``seed + k``, as :func:`episode_records`)."""
    visited: list[np.ndarray] = []
    k = 0
    while len(visited) < n:
        episode_records(act, task, 1, seed + k, max_episode_steps, visited)
        k += 1
    return np.stack(visited[:n])


def episode_returns(act: Callable[[np.ndarray], np.ndarray], task: TaskSpec, episodes: int, seed: int,
                    max_episode_steps: int = 1000) -> list[float]:
    """Returns of ``episodes`` episodes (:func:`episode_records`)."""
    return [total for total, _, _ in episode_records(act, task, episodes, seed, max_episode_steps)]


def returns_table(results: dict[str, dict]) -> str:
    """The one printed shape of an evaluation: a Markdown row per head (``ssrl evaluate``, ROS ``evaluate``).

    ``results`` maps a task name to ``{"returns": [...], "mean": m}`` and, when the closed
    loop was compared with the in-process evaluator, ``"offline_returns"``.
    """
    offline = any("offline_returns" in r for r in results.values())
    head = "| head | episodes | mean | min | max |" + (" offline mean | equal |" if offline else "")
    lines = [head, "|---|---:|---:|---:|---:|" + ("---:|---|" if offline else "")]
    for name, r in results.items():
        x = r["returns"]
        line = f"| {name} | {len(x)} | {r['mean']:.1f} | {min(x):.1f} | {max(x):.1f} |"
        if offline:
            off = r.get("offline_returns", [])
            same = len(off) == len(x) and all(abs(a - b) <= 1e-9 * max(1.0, abs(b)) for a, b in zip(x, off))
            line += f" {np.mean(off):.1f} | {'yes' if same else 'NO'} |" if off else " – | – |"
        lines.append(line)
    return "\n".join(lines)


def task_floors(tasks: list[TaskSpec], data: list, seed: int, episodes: int, max_episode_steps: int) -> list[dict[str, float]]:
    """Per task: zero-action and uniform-random returns over the learner's evaluation episodes
    (reset seeds ``seed*1000 + k``), and the mean and best whole-episode return of its data."""
    rng = np.random.default_rng(seed)
    out = []
    for task, d in zip(tasks, data):
        act_dim = d.actions.shape[1]
        returns = d.whole_episode_returns()
        out.append({
            "zero action": float(np.mean(episode_returns(lambda _o: np.zeros(act_dim), task, episodes, seed * 1000,
                                                         max_episode_steps))),
            "uniform random": float(np.mean(episode_returns(lambda _o: rng.uniform(-1, 1, act_dim), task, episodes,
                                                            seed * 1000, max_episode_steps))),
            "data, mean episode": float(np.mean(returns)), "data, best episode": float(np.max(returns))})
    return out
