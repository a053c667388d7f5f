"""EWC (Kirkpatrick et al., 2017): a quadratic penalty on the shared trunk weighted by Fisher information.

After each task, the diagonal Fisher of π's shared parameters is estimated from squared
per-sample gradients of the behaviour-cloning log-likelihood (Gaussian, unit variance)
on the task's states; Fishers add up over tasks. Later tasks minimise
``L + λ/2 Σ F (θ - θ*)²`` with θ* the parameters after the previous task. Heads are not
penalised: each task owns its own. :class:`TrunkAnchor` holds that memory and :class:`AnchoredTrunk`
adds it to a method, so the variant ``ss-rl-anchored`` adds the same penalty to SS-RL's Eq. (13).
"""

from __future__ import annotations

from typing import Any

import torch

from ssrl_core.baselines.base import ContinualMethod, TaskContext
from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.selection import Trajectory


class TrunkAnchor:
    """EWC's memory of the trunk π_s: the Fisher summed over tasks and the parameters θ* after the last task."""

    def __init__(self) -> None:
        self.fisher: dict[str, torch.Tensor] = {}
        self.anchor: dict[str, torch.Tensor] = {}

    def penalised(self, policy: MultiHeadPolicy, loss: torch.Tensor, lam: float) -> torch.Tensor:
        """``loss + λ/2 Σ F (θ - θ*)²`` (``loss`` itself before the first task has ended)."""
        if not self.fisher:
            return loss
        penalty = sum((self.fisher[n] * (p - self.anchor[n]) ** 2).sum() for n, p in policy.trunk.named_parameters())
        return loss + 0.5 * lam * penalty

    def consolidate(self, policy: MultiHeadPolicy, ctx: TaskContext, samples: int) -> float:
        """Add the task's Fisher (``samples`` states of D_task), anchor at the current θ; the mean Fisher."""
        n = min(samples, len(ctx.obs))
        idx = torch.randperm(len(ctx.obs), generator=ctx.generator)[:n]
        fisher = {name: torch.zeros_like(p) for name, p in policy.trunk.named_parameters()}
        for i in idx:
            policy.zero_grad(set_to_none=True)
            # log N(a | π(s), I) up to a constant: its score is the gradient of -0.5 (π(s) - a)².
            (0.5 * ((policy(ctx.obs[i:i + 1], ctx.task) - ctx.actions[i:i + 1]) ** 2).sum()).backward()
            for name, p in policy.trunk.named_parameters():
                fisher[name] += p.grad.detach() ** 2 / n
        policy.zero_grad(set_to_none=True)
        for name, f in fisher.items():
            self.fisher[name] = self.fisher.get(name, torch.zeros_like(f)) + f
        self.anchor = {name: p.detach().clone() for name, p in policy.trunk.named_parameters()}
        return float(sum(f.mean() for f in self.fisher.values()) / len(self.fisher))

    def state(self) -> dict[str, Any]:
        return {"fisher": self.fisher, "anchor": self.anchor}

    def load_state(self, state: dict[str, Any], device: torch.device) -> None:
        self.fisher = {k: v.to(device) for k, v in state["fisher"].items()}
        self.anchor = {k: v.to(device) for k, v in state["anchor"].items()}


class AnchoredTrunk(ContinualMethod):
    """EWC's penalty on the trunk over the hooks of the next class in the MRO (λ and samples from ``cfg.baselines``).

    On its own it is EWC over Finetune's hooks; ``ss-rl-anchored`` puts it before SS-RL."""

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.trunk_anchor = TrunkAnchor()

    def extra_loss(self, policy: MultiHeadPolicy, ctx: TaskContext, new_loss: torch.Tensor) -> torch.Tensor:
        return self.trunk_anchor.penalised(policy, super().extra_loss(policy, ctx, new_loss), self.cfg.baselines.ewc_lambda)

    def build_memory(self, policy: MultiHeadPolicy, ctx: TaskContext) -> tuple[list[Trajectory], list[int], dict[str, float]]:
        pool, chosen, stats = super().build_memory(policy, ctx)
        return pool, chosen, {**stats, "fisher_mean": self.trunk_anchor.consolidate(policy, ctx, self.cfg.baselines.ewc_samples)}

    def state(self) -> dict[str, Any]:
        return {**super().state(), **self.trunk_anchor.state()}

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        self.trunk_anchor.load_state(state, self.device)


class EWC(AnchoredTrunk):
    """Elastic weight consolidation on the trunk π_s."""

    name = "ewc"
