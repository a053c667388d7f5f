"""The simulator that sim_node serves: one family's robot stepping through tasks.

Episodes carry a lifetime-unique id; the k-th episode since the last task switch or
restart resets with seed ``seed + k``, as the offline evaluator
(:func:`ssrl_core.evaluate.episode_returns`) does, so a run driven by the same actions
is reproducible step for step and evaluations over ROS equal offline ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ssrl_core.data import Transition
from ssrl_core.envs import DEFAULT_MAX_EPISODE_STEPS, TaskEnv
from ssrl_core.tasks import TaskSequence, TaskSpec


class StaleAction(ValueError):
    """An action that answers an earlier observation (dropped in lockstep)."""


@dataclass(frozen=True)
class StepResult:
    """What one step produced; ``obs`` is the observation the next action answers."""

    transition: Transition
    obs: np.ndarray
    episode_return: float
    episode_done: bool


class Simulator:
    """Steps a :class:`TaskEnv` over the tasks of a sequence.

    Args:
        sequence: the tasks that can be switched to.
        task_index: the initial task.
        seed: base seed of episode resets.
        max_episode_steps: truncation horizon.
    """

    def __init__(self, sequence: TaskSequence, task_index: int = 0, seed: int = 0,
                 max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS):
        self.sequence = sequence
        self.seed = int(seed)
        self.env = TaskEnv(sequence.family, sequence.find(task_index), max_episode_steps)
        self.act_dim = int(self.env.action_space.shape[0])
        self.obs_dim = int(self.env.observation_space.shape[0])
        self.episode = -1
        self.episode_in_task = -1
        self.episode_return = 0.0
        self.obs = self.reset()

    @property
    def task(self) -> TaskSpec:
        """The active task."""
        return self.env.task

    @property
    def step_index(self) -> int:
        """Steps taken in the current episode (the step the next action makes)."""
        return int(self.env.elapsed_steps)

    def restart(self) -> np.ndarray:
        """Start the active task over: the next episode resets with ``seed + 0``."""
        self.episode_in_task = -1
        return self.reset()

    def reset(self) -> np.ndarray:
        """Start the next episode of the active task; returns its first observation."""
        self.episode += 1
        self.episode_in_task += 1
        self.episode_return = 0.0
        obs, _ = self.env.reset(seed=self.seed + self.episode_in_task)
        self.obs = np.asarray(obs, dtype=np.float64)
        return self.obs

    def switch(self, key: int | str) -> TaskSpec:
        """Make task ``key`` (index or name) active and start a new episode.

        Raises:
            ValueError: the sequence has no such task (the active task is kept).
        """
        task = self.sequence.find(key)
        self.env.set_task(task)
        self.restart()
        return task

    def check_action(self, action: np.ndarray) -> np.ndarray:
        """The action as float64, or ValueError naming what is wrong with it."""
        action = np.asarray(action, dtype=np.float64).ravel()
        if action.shape != (self.act_dim,):
            raise ValueError(f"action has {action.size} values, {self.task.family} expects {self.act_dim}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action holds NaN or inf: {action.tolist()}")
        return action

    def check_current(self, episode: float, step: float) -> None:
        """Raise :class:`StaleAction` unless (episode, step) is where the simulation is."""
        if (episode, step) != (self.episode, self.step_index):
            raise StaleAction(f"action answers episode {episode:g} step {step:g}, "
                              f"the simulation is at episode {self.episode} step {self.step_index}")

    def step(self, action: np.ndarray) -> StepResult:
        """One control step; resets automatically when the episode ends."""
        action = np.clip(self.check_action(action), self.env.action_space.low, self.env.action_space.high)
        step_index = self.step_index
        next_obs, reward, terminated, truncated, _ = self.env.step(action)
        next_obs = np.asarray(next_obs, dtype=np.float64)
        self.episode_return += float(reward)
        t = Transition(self.obs, action, float(reward), next_obs, terminated, truncated, self.task.index, self.episode, step_index)
        ret = self.episode_return
        done = terminated or truncated
        obs = self.reset() if done else next_obs
        self.obs = obs
        return StepResult(t, obs, ret, done)

    def observation_record(self) -> list[tuple[str, np.ndarray]]:
        """The published observation: ``obs``, then the ``task``, ``episode`` and ``step`` it belongs to."""
        return [("obs", self.obs), ("task", np.array([self.task.index])), ("episode", np.array([self.episode])),
                ("step", np.array([self.step_index]))]

    def joint_state(self) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
        """(names, positions, velocities, actuator efforts) of the robot's joints."""
        model, data = self.env.mj_model, self.env.mj_data
        names = self.env.joint_names
        pos = np.array([data.qpos[model.joint(n).qposadr[0]] for n in names])
        vel = np.array([data.qvel[model.joint(n).dofadr[0]] for n in names])
        effort = np.zeros(len(names))
        for a in range(model.nu):
            j = model.actuator_trnid[a, 0]
            name = model.joint(j).name
            if name in names:
                effort[names.index(name)] = data.actuator_force[a]
        return names, pos, vel, effort
