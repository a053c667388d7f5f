"""Transitions and their flat message layout.

A transition (s, a, r, s', terminated, truncated, task, episode, step) travels and is
stored as one ``std_msgs/Float64MultiArray``: each entry of ``layout.dim`` names one
field and its length (``label``, ``size``; ``stride`` = ``size``) in the order of
:data:`TRANSITION_FIELDS`, and ``data`` is their concatenation. Integers (task,
episode, step) and flags are exact in float64.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

TRANSITION_FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "truncated", "task", "episode", "step")
"""Field order of a packed transition."""


@dataclass(frozen=True)
class Transition:
    """One environment step of a dataset."""

    obs: np.ndarray
    action: np.ndarray
    reward: float
    next_obs: np.ndarray
    terminated: bool
    truncated: bool
    task: int
    episode: int
    step: int


def layout_sizes(obs_dim: int, act_dim: int) -> list[tuple[str, int]]:
    """(label, size) of every field for the given dimensions."""
    sizes = {"obs": obs_dim, "action": act_dim, "next_obs": obs_dim}
    return [(name, sizes.get(name, 1)) for name in TRANSITION_FIELDS]


def pack_transition(t: Transition) -> np.ndarray:
    """Flatten a transition into the float64 ``data`` of its message."""
    return np.concatenate(
        [
            np.asarray(t.obs, dtype=np.float64).ravel(),
            np.asarray(t.action, dtype=np.float64).ravel(),
            [t.reward],
            np.asarray(t.next_obs, dtype=np.float64).ravel(),
            [float(t.terminated), float(t.truncated), float(t.task), float(t.episode), float(t.step)],
        ]
    )


def unpack_transition(layout: Sequence[tuple[str, int]], data: Sequence[float] | np.ndarray) -> Transition:
    """Rebuild a transition from a message's (label, size) layout and data.

    Raises:
        ValueError: the labels are not :data:`TRANSITION_FIELDS`, sizes do not add up
            to the data length, or a value is NaN/inf or not an integer where one is due.
    """
    labels = tuple(label for label, _ in layout)
    if labels != TRANSITION_FIELDS:
        raise ValueError(f"transition layout labels {labels} differ from {TRANSITION_FIELDS}")
    arr = np.asarray(data, dtype=np.float64)
    total = sum(size for _, size in layout)
    if arr.shape != (total,):
        raise ValueError(f"transition data has {arr.size} values, its layout declares {total}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("transition holds NaN or inf")
    parts: dict[str, np.ndarray] = {}
    offset = 0
    for label, size in layout:
        parts[label] = arr[offset : offset + size]
        offset += size
    if parts["obs"].size != parts["next_obs"].size:
        raise ValueError(f"obs has {parts['obs'].size} values but next_obs {parts['next_obs'].size}")
    for name in ("reward", "terminated", "truncated", "task", "episode", "step"):
        if parts[name].size != 1:
            raise ValueError(f"transition field {name} must hold one value, holds {parts[name].size}")
    ints = {name: float(parts[name][0]) for name in ("terminated", "truncated", "task", "episode", "step")}
    for name, value in ints.items():
        if value != int(value) or value < 0:
            raise ValueError(f"transition field {name} must be a non-negative integer, got {value}")
    return Transition(
        obs=parts["obs"].copy(),
        action=parts["action"].copy(),
        reward=float(parts["reward"][0]),
        next_obs=parts["next_obs"].copy(),
        terminated=bool(ints["terminated"]),
        truncated=bool(ints["truncated"]),
        task=int(ints["task"]),
        episode=int(ints["episode"]),
        step=int(ints["step"]),
    )


@dataclass
class TransitionArrays:
    """A dataset as stacked arrays (one row per transition), in file order."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    task: np.ndarray
    episode: np.ndarray
    step: np.ndarray

    def __len__(self) -> int:
        return int(self.rewards.shape[0])

    @staticmethod
    def stack(transitions: Iterable[Transition]) -> "TransitionArrays":
        """Stack transitions; raises ValueError when there are none or dimensions differ."""
        items = list(transitions)
        if not items:
            raise ValueError("no transitions to stack")
        dims = {(t.obs.size, t.action.size) for t in items}
        if len(dims) != 1:
            raise ValueError(f"transitions of different (obs, action) sizes: {sorted(dims)}")
        return TransitionArrays(
            obs=np.stack([t.obs for t in items]),
            actions=np.stack([t.action for t in items]),
            rewards=np.array([t.reward for t in items]),
            next_obs=np.stack([t.next_obs for t in items]),
            terminated=np.array([t.terminated for t in items]),
            truncated=np.array([t.truncated for t in items]),
            task=np.array([t.task for t in items], dtype=np.int64),
            episode=np.array([t.episode for t in items], dtype=np.int64),
            step=np.array([t.step for t in items], dtype=np.int64),
        )

    def whole_episode_returns(self) -> np.ndarray:
        """Returns of the episodes that end in the data (a cut last one left out), or of all when none ends."""
        whole = int((self.terminated | self.truncated).sum())
        returns = self.episode_returns()
        return returns[:whole] if whole else returns

    def episode_returns(self) -> np.ndarray:
        """Undiscounted return of every episode present, in order of first appearance."""
        _, first, inverse = np.unique(self.episode, return_index=True, return_inverse=True)
        sums = np.bincount(inverse, weights=self.rewards)
        return sums[np.argsort(first)]
