"""Gymnasium environments of the task families on MuJoCo v5 models.

:class:`TaskEnv` wraps Gymnasium's raw ``HalfCheetahEnv``, ``AntEnv`` and ``Walker2dEnv``
(v5) and recomputes the reward of the active :class:`~ssrl_core.tasks.TaskSpec`
(MACAW/OER definitions; README, *Task families*). Reward terms are returned in ``info``.
Episodes are truncated at ``max_episode_steps`` (1000 by default, as OER's scorer).
Actions are clipped to the action space before they reach the physics.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv

from ssrl_core.tasks import FAMILY_DIMS, WALKER_PARAM_BASES, TaskSpec, check_family

DEFAULT_MAX_EPISODE_STEPS = 1000
CHEETAH_CTRL_COST = 0.05


CHEETAH_TOTAL_MASS = 14.0
"""Total mass that Gymnasium's half_cheetah.xml sets with the deprecated compiler attribute ``settotalmass``."""


@functools.lru_cache(maxsize=1)
def cheetah_xml() -> str:
    """Gymnasium's half_cheetah.xml without the deprecated ``settotalmass``, with the same masses.

    The compiler's ``settotalmass`` scales every body's mass and inertia by one factor; the
    geoms' density (default 1000) scaled by that factor gives the same masses and inertias,
    since both follow from the geoms. Written once to a temporary folder (never the working
    directory); MuJoCo then has nothing to warn about.
    """
    import mujoco

    src = Path(gym.envs.mujoco.__file__).parent / "assets" / "half_cheetah.xml"
    text = src.read_text()
    stripped = re.sub(r'\s*settotalmass="[^"]*"', "", text)
    unscaled = mujoco.MjModel.from_xml_string(stripped)
    factor = CHEETAH_TOTAL_MASS / float(unscaled.body_mass.sum())
    scaled = re.sub(r"(<default>\s*<joint[^>]*/>\s*<geom )", rf'\1density="{1000.0 * factor!r}" ', stripped, count=1)
    if scaled == stripped:
        raise RuntimeError(f"{src}: unexpected layout, cannot set the geom density")
    folder = Path(tempfile.gettempdir()) / f"ssrl-assets-{os.getuid()}"
    folder.mkdir(exist_ok=True)
    out = folder / f"half_cheetah-{hashlib.sha1(scaled.encode()).hexdigest()[:12]}.xml"
    if not out.exists():
        tmp = out.with_name(f"{out.name}.{os.getpid()}.part")
        tmp.write_text(scaled)
        os.replace(tmp, out)
    return str(out)


def _base_env(family: str) -> gym.Env:
    if family == "cheetah-vel":
        return HalfCheetahEnv(xml_file=cheetah_xml())
    if family == "ant-dir":
        # 27-dim observation qpos[2:] + qvel; contact cost 5e-4 on clip(cfrc_ext, -1, 1).
        return AntEnv(include_cfrc_ext_in_observation=False)
    return Walker2dEnv()


class TaskEnv(gym.Env):
    """One family's MuJoCo robot whose reward follows the active task.

    Args:
        family: ``ant-dir``, ``cheetah-vel`` or ``walker-dir``.
        task: the initial task; when omitted, a neutral default (goal angle 0,
            target velocity 1 m/s, unmodified walker physics).
        max_episode_steps: truncation horizon.
    """

    def __init__(self, family: str, task: TaskSpec | None = None, max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS):
        check_family(family)
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        self.env = _base_env(family)
        self.observation_space = self.env.observation_space
        self.action_space = self.env.action_space
        self.metadata = {"render_modes": []}
        self.family = family
        self.max_episode_steps = int(max_episode_steps)
        self.elapsed_steps = 0
        model = self.env.unwrapped.model
        self._base_physics = {key: getattr(model, key).copy() for key in WALKER_PARAM_BASES}
        self.task = task if task is not None else default_task(family)
        self.set_task(self.task)

    @property
    def joint_names(self) -> list[str]:
        """Names of the model's joints (MuJoCo order), excluding the free root of the ant."""
        model = self.env.unwrapped.model
        names = [model.joint(i).name for i in range(model.njnt)]
        return [n for n in names if n and model.joint(n).type[0] != 0]

    def set_task(self, task: TaskSpec) -> None:
        """Switch the task; takes effect from the next step (call ``reset`` to start an episode)."""
        if task.family != self.family:
            raise ValueError(f"task {task.name} is of family {task.family}, this environment is {self.family}")
        TaskSpec.from_dict(task.to_dict())  # validates the parameters
        self.task = task
        if self.family == "walker-dir":
            model = self.env.unwrapped.model
            for key in WALKER_PARAM_BASES:
                mult = np.asarray(task.params[key], dtype=np.float64).reshape(self._base_physics[key].shape)
                getattr(model, key)[:] = self._base_physics[key] * mult

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode of the active task."""
        self.elapsed_steps = 0
        super().reset(seed=seed)
        obs, info = self.env.reset(seed=seed, options=options)
        info["task"] = self.task.index
        return obs, info

    def step(self, action):
        """Advance one control step; reward of the active task, terms in ``info``."""
        action = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        obs, _, terminated, _, info = self.env.step(action)
        reward, terms = self._task_reward(action, info)
        info.update(terms)
        info["task"] = self.task.index
        self.elapsed_steps += 1
        truncated = (not terminated) and self.elapsed_steps >= self.max_episode_steps
        return obs, reward, bool(terminated), bool(truncated), info

    @property
    def dt(self) -> float:
        """Control period in seconds (frame skip × MuJoCo timestep)."""
        return float(self.env.unwrapped.dt)

    @property
    def mj_model(self):
        """The MuJoCo model."""
        return self.env.unwrapped.model

    @property
    def mj_data(self):
        """The MuJoCo data."""
        return self.env.unwrapped.data

    def close(self) -> None:
        """Release the MuJoCo model."""
        self.env.close()

    def _task_reward(self, action: np.ndarray, info: dict[str, Any]) -> tuple[float, dict[str, float]]:
        if self.family == "cheetah-vel":
            goal = self.task.params["goal_velocity"]
            terms = {
                "reward_velocity": -abs(info["x_velocity"] - goal),
                "reward_ctrl": -CHEETAH_CTRL_COST * float(np.sum(np.square(action))),
            }
        elif self.family == "ant-dir":
            angle = self.task.params["goal_angle"]
            terms = {
                "reward_direction": float(np.cos(angle) * info["x_velocity"] + np.sin(angle) * info["y_velocity"]),
                "reward_ctrl": float(info["reward_ctrl"]),
                "reward_contact": float(info["reward_contact"]),
                "reward_survive": float(info["reward_survive"]),
            }
        else:  # walker-dir: Walker2d-v5's own reward on randomised physics
            terms = {
                "reward_forward": float(info["reward_forward"]),
                "reward_ctrl": float(info["reward_ctrl"]),
                "reward_survive": float(info["reward_survive"]),
            }
        return float(sum(terms.values())), terms


def default_task(family: str) -> TaskSpec:
    """The neutral task of a family, used before a sequence is given."""
    check_family(family)
    if family == "cheetah-vel":
        return TaskSpec(family, 0, {"goal_velocity": 1.0})
    if family == "ant-dir":
        return TaskSpec(family, 0, {"goal_angle": 0.0})
    params = {key: np.ones(v.shape).tolist() for key, v in _walker_shapes().items()}
    return TaskSpec(family, 0, params)


def _walker_shapes() -> dict[str, np.ndarray]:
    model = Walker2dEnv().unwrapped.model
    return {key: getattr(model, key) for key in WALKER_PARAM_BASES}


def make_env(task: TaskSpec, max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS) -> TaskEnv:
    """A :class:`TaskEnv` of ``task``'s family with ``task`` active."""
    return TaskEnv(task.family, task, max_episode_steps)


def env_dims(family: str) -> tuple[int, int]:
    """(observation dim, action dim) of a family: ant 27/8, cheetah 17/6, walker 17/6."""
    return FAMILY_DIMS[check_family(family)]
