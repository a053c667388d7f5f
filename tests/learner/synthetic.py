"""Synthetic datasets written as real MCAP task folders (cheetah-vel dimensions unless told)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ssrl_core.bag import BagWriter
from ssrl_core.data import Transition
from ssrl_core.tasks import FAMILY_DIMS, sample_sequence


def task_actions(task: int, obs: np.ndarray, act_dim: int = 6) -> np.ndarray:
    """A different fixed behaviour per task: a = tanh(W_task s)."""
    w = np.random.default_rng(100 + task).normal(0, 0.6, (obs.shape[-1], act_dim))
    return np.tanh(obs @ w)


def write_task_folder(folder: Path, n_tasks: int = 2, episodes: int = 8, length: int = 50, seed: int = 0,
                      family: str = "cheetah-vel") -> Path:
    """``folder/task-<i>.mcap`` with behaviour data of ``task_actions`` and a reward that ignores the action."""
    seq = sample_sequence(family, 0, n_tasks)
    obs_dim, act_dim = FAMILY_DIMS[family]
    rng = np.random.default_rng(seed)
    for task in range(n_tasks):
        w = BagWriter(folder / f"task-{task}.mcap", {"family": family, "task": json.dumps(seq[task].to_dict()),
                                                     "sequence": seq.to_json(), "quality": "synthetic"})
        for ep in range(episodes):
            obs = rng.normal(size=obs_dim) + task
            for step in range(length):
                nxt = rng.normal(size=obs_dim) + task
                w.write_transition(Transition(obs, task_actions(task, obs, act_dim), 1.0, nxt, False, step == length - 1, task,
                                              ep, step), ep * length + step)
                obs = nxt
        w.close()
    return folder


def move_folder_once_read(monkeypatch) -> None:
    """Make ``ssrl_core.bag.load_task_folder`` rename the folder it has just read: any later open of the path fails."""
    import ssrl_core.bag as bag

    real = bag.load_task_folder

    def read_then_move(folder):
        out = real(folder)
        Path(folder).rename(Path(folder).with_name("moved"))
        return out

    monkeypatch.setattr(bag, "load_task_folder", read_then_move)
