"""The hooks a continual-learning method plugs into the loop of :mod:`ssrl_core.continual`.

The default hooks are Finetune's: no protection of earlier tasks. A method overrides
only what it needs; each hook returns values instead of mutating the loop's state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch

from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.selection import Trajectory
from ssrl_core.tasks import TaskSpec


@dataclass
class TaskContext:
    """What a hook may use about the task being learned."""

    task: int
    n_tasks: int
    steps: int
    batch_size: int
    obs: torch.Tensor
    """Normalised states of D_task."""
    actions: torch.Tensor
    trajectories: list[Trajectory]
    generator: torch.Generator
    seed: int
    max_episode_steps: int
    previous: MultiHeadPolicy | None = None
    """π as it was before this task (frozen), for labelling generated states."""
    distill: Callable[[int], None] | None = None
    """Phase 1 only: run more Eq. (13) updates against the teacher."""
    buffers: dict[int, tuple[np.ndarray, np.ndarray]] | None = None
    """Phase 1 only: the stored buffers B_j (raw states, Eq. 13's targets) of the tasks learned so far."""
    progress: Callable[[int], Any] | None = None
    device: torch.device = torch.device("cpu")
    """Where the learner computes (``obs`` and ``actions`` lie there; the generator draws there)."""
    tasks: tuple[TaskSpec, ...] = ()
    """The sequence's tasks. No offline method reads them; only the ``ss-rl-simhold`` diagnostics, which roll old
    heads out in the simulator."""


class ContinualMethod:
    """Finetune: train every task in turn with nothing to protect the earlier ones."""

    name = "finetune"
    rehearsal = False
    """Whether Eq. (13)'s replay term over stored buffers B_j applies."""

    def __init__(self, cfg: Any):
        self.cfg = cfg
        self.device = torch.device("cpu")
        """Where the method's models and tensors live (:func:`~ssrl_core.baselines.make_method` sets the learner's)."""

    def begin_task(self, policy: MultiHeadPolicy, ctx: TaskContext) -> None:
        """Before phase 1 of a task."""

    def extra_loss(self, policy: MultiHeadPolicy, ctx: TaskContext, new_loss: torch.Tensor) -> torch.Tensor:
        """The phase-1 loss of π given Eq. (13)'s (a penalty or generated replay may be added)."""
        return new_loss

    def before_step(self, policy: MultiHeadPolicy) -> None:
        """After backward, before the optimiser step (e.g. to zero frozen gradients)."""

    def end_phase1(self, policy: MultiHeadPolicy, ctx: TaskContext) -> None:
        """After phase 1, while the teacher still exists (``ctx.distill``)."""

    def train_models(self, ctx: TaskContext) -> dict[str, float]:
        """Phase 2: the method's own models of the task; returns statistics."""
        return {}

    def build_memory(self, policy: MultiHeadPolicy, ctx: TaskContext) -> tuple[list[Trajectory], list[int], dict[str, float]]:
        """Phase 3: (trajectory pool, indices kept in B_task, statistics)."""
        return ctx.trajectories, [], {}

    def state(self) -> dict[str, Any]:
        """What a checkpoint must keep of the method (tensors and plain values)."""
        return {}

    def load_state(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`state`."""


def sample(x: torch.Tensor, n: int, gen: torch.Generator) -> torch.Tensor:
    """``n`` rows of ``x`` drawn uniformly with replacement."""
    return x[torch.randint(len(x), (n,), generator=gen, device=x.device)]
