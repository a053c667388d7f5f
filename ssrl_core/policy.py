"""The multi-head continual policy π = [π_s, h_i] (paper Sec. IV-C).

A shared trunk π_s and one output head h_i per task (``ModuleDict`` keyed by task
index); each head has the state normalisation of its task's dataset. Heads of earlier
tasks stay in the policy and in every checkpoint. :meth:`MultiHeadPolicy.numpy_head`
gives an autograd-free NumPy forward pass for evaluation and serving.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from torch import nn

from ssrl_core.networks import Normalizer, mlp

FREE = -1
"""Owner of a trunk weight that no task keeps yet (PackNet releases it for the task in training)."""


class MultiHeadPolicy(nn.Module):
    """Shared trunk + per-task tanh heads over normalised observations."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (256, 256)):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden = obs_dim, act_dim, tuple(hidden)
        self.trunk = nn.Sequential(*mlp(obs_dim, hidden[-1], hidden[:-1]), nn.ReLU())
        self.heads = nn.ModuleDict()
        self.normalizers: dict[int, Normalizer] = {}
        self.trunk_owner: dict[str, torch.Tensor] = {}
        """Optional task ownership of trunk weights (PackNet): head j uses only weights owned by tasks ≤ j; the free
        ones (owner ``FREE``, released for the task in training) only the newest head, which trains them."""

    @property
    def tasks(self) -> list[int]:
        """Task indices that have a head, in order of creation."""
        return [int(k) for k in self.heads.keys()]

    def add_head(self, task: int, normalizer: Normalizer) -> None:
        """Create head ``task`` (a new task starts) with its dataset's normalisation."""
        if str(task) in self.heads:
            raise ValueError(f"the policy already has a head for task {task}")
        device = next(self.trunk.parameters()).device
        self.heads[str(task)] = nn.Linear(self.hidden[-1], self.act_dim).to(device)  # initialised on the CPU
        self.normalizers[task] = normalizer

    def to_device(self, device: torch.device) -> "MultiHeadPolicy":
        """Move the weights and PackNet's ownership masks to ``device`` (in place; returns self)."""
        self.to(device)
        self.trunk_owner = {k: v.to(device) for k, v in self.trunk_owner.items()}
        return self

    def head(self, task: int) -> nn.Module:
        """Head module of ``task``; ValueError naming the known heads otherwise."""
        if str(task) not in self.heads:
            raise ValueError(f"the policy has no head for task {task}; heads: {self.tasks}")
        return self.heads[str(task)]

    def forward(self, obs_normalised: torch.Tensor, task: int) -> torch.Tensor:
        """π_task(s) for already-normalised observations."""
        return torch.tanh(self.head(task)(self.trunk(obs_normalised)))

    def numpy_head(self, task: int) -> Callable[[np.ndarray], np.ndarray]:
        """NumPy π_task over raw observations ([obs_dim] or [B, obs_dim]); no autograd."""
        norm = self.normalizers[task]
        names = [f"{i}.weight" for i, m in enumerate(self.trunk) if isinstance(m, nn.Linear)]
        layers = [m for m in self.trunk if isinstance(m, nn.Linear)] + [self.head(task)]
        newest = task == max(self.tasks)
        weights = []
        for k, m in enumerate(layers):
            w = m.weight.detach().clone()
            owner = self.trunk_owner.get(names[k]) if k < len(names) else None
            if owner is not None:
                w[(owner > task) | ((owner == FREE) & (not newest))] = 0.0
            weights.append((w.cpu().numpy().T.copy(), m.bias.detach().cpu().numpy().copy()))

        def act(obs: np.ndarray) -> np.ndarray:
            x = norm(obs)
            for w, b in weights[:-1]:
                x = np.maximum(x @ w + b, 0.0)
            w, b = weights[-1]
            return np.tanh(x @ w + b)

        return act

    def checkpoint_state(self) -> dict:
        """Weights, dimensions and normalisation statistics, for a checkpoint file."""
        return {
            "obs_dim": self.obs_dim, "act_dim": self.act_dim, "hidden": list(self.hidden),
            "weights": self.state_dict(),
            "normalizers": {str(k): v.state() for k, v in self.normalizers.items()},
            "head_order": self.tasks,
            "trunk_owner": dict(self.trunk_owner),
        }

    @staticmethod
    def from_checkpoint_state(state: dict) -> "MultiHeadPolicy":
        """Rebuild a policy saved by :meth:`checkpoint_state`."""
        policy = MultiHeadPolicy(int(state["obs_dim"]), int(state["act_dim"]), tuple(state["hidden"]))
        for task in state["head_order"]:
            policy.add_head(int(task), Normalizer.from_state(state["normalizers"][str(task)]))
        policy.load_state_dict(state["weights"])
        policy.trunk_owner = dict(state.get("trunk_owner", {}))
        return policy


def relative_drift(before: nn.Module, after: nn.Module) -> float:
    """How far a module (the trunk π_s, or one head) has moved: ||θ_after − θ_before|| / ||θ_before||."""
    with torch.no_grad():
        b = torch.cat([p.flatten() for p in before.parameters()])
        a = torch.cat([p.flatten() for p in after.parameters()])
        return float((a - b).norm() / b.norm())
