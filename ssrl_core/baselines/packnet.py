"""PackNet (Mallya & Lazebnik, 2018): prune, retrain and freeze a share of the trunk per task.

After phase 1 of task i, the free trunk weights (owned by no earlier task) are pruned
by magnitude so that every remaining task gets an equal share: a fraction
``tasks_left / (tasks_left + 1)`` of them is set to zero and released; the kept ones are
retrained briefly against the teacher and then frozen as task i's. Biases are frozen
after the first task; heads are untouched (each task owns its own). The ownership is
kept in the policy (``MultiHeadPolicy.trunk_owner``, saved in checkpoints), so head j
uses the trunk weights of tasks ≤ j only, in evaluation and in policy_node alike.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from ssrl_core.baselines.base import ContinualMethod, TaskContext
from ssrl_core.policy import FREE, MultiHeadPolicy


class PackNet(ContinualMethod):
    """Iterative pruning with per-weight task ownership."""

    name = "packnet"

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.owner: dict[str, torch.Tensor] = {}
        """The policy's ``trunk_owner`` (task index per trunk weight, -1 = free)."""
        self.current = 0
        self.retraining = False

    def _weights(self, policy: MultiHeadPolicy) -> dict[str, nn.Parameter]:
        return {n: p for n, p in policy.trunk.named_parameters() if n.endswith("weight")}

    def begin_task(self, policy: MultiHeadPolicy, ctx: TaskContext) -> None:
        self.current = ctx.task
        if not policy.trunk_owner:
            policy.trunk_owner = {n: torch.full_like(p, FREE, dtype=torch.int64) for n, p in self._weights(policy).items()}
        self.owner = policy.trunk_owner

    def before_step(self, policy: MultiHeadPolicy) -> None:
        for name, p in policy.trunk.named_parameters():
            if p.grad is None:
                continue
            if name in self.owner:
                frozen = self.owner[name] != FREE if not self.retraining else self.owner[name] != self.current
                p.grad[frozen] = 0.0
            elif self.current > 0:  # biases: frozen after the first task
                p.grad.zero_()

    def end_phase1(self, policy: MultiHeadPolicy, ctx: TaskContext) -> None:
        tasks_left = ctx.n_tasks - ctx.task - 1
        prune = tasks_left / (tasks_left + 1)
        with torch.no_grad():
            for name, p in self._weights(policy).items():
                free = self.owner[name] == FREE
                values = p[free].abs()
                keep = int(round(values.numel() * (1 - prune)))
                if keep <= 0:
                    p[free] = 0.0
                    continue
                threshold = values.kthvalue(values.numel() - keep + 1).values if keep < values.numel() else values.min() - 1
                kept = free & (p.abs() >= threshold)
                self.owner[name][kept] = ctx.task
                p[free & ~kept] = 0.0
        steps = int(round(ctx.steps * self.cfg.baselines.packnet_retrain_fraction))
        if steps and ctx.distill is not None:
            self.retraining = True
            ctx.distill(steps)
            self.retraining = False
        with torch.no_grad():  # released weights stay zero for the next task to start from
            for name, p in self._weights(policy).items():
                p[self.owner[name] == FREE] = 0.0

    def load_state(self, state: dict[str, Any]) -> None:
        self.owner = {}  # taken from the restored policy when the next task begins
