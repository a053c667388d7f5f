"""Neural-network building blocks shared by every learner (one implementation each)."""

from __future__ import annotations

import math
import random

import numpy as np
import torch
from torch import nn


def set_seed(seed: int) -> torch.Generator:
    """Seed Python, NumPy and torch; returns a torch generator seeded the same way."""
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def mlp(in_dim: int, out_dim: int, hidden: tuple[int, ...] = (256, 256), out_act: nn.Module | None = None) -> nn.Sequential:
    """A ReLU multilayer perceptron."""
    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers += [nn.Linear(last, h), nn.ReLU()]
        last = h
    layers.append(nn.Linear(last, out_dim))
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


class EnsembleLinear(nn.Module):
    """``E`` independent linear layers applied in one batched matmul: [E, B, in] -> [E, B, out]."""

    def __init__(self, members: int, in_dim: int, out_dim: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_dim)
        self.weight = nn.Parameter(torch.empty(members, in_dim, out_dim).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.empty(members, 1, out_dim).uniform_(-bound, bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleMLP(nn.Module):
    """``E`` ReLU MLPs evaluated together; input [B, in] (shared) or [E, B, in]."""

    def __init__(self, members: int, in_dim: int, out_dim: int, hidden: tuple[int, ...] = (256, 256)):
        super().__init__()
        self.members = members
        dims = (in_dim, *hidden)
        self.hidden = nn.ModuleList(EnsembleLinear(members, a, b) for a, b in zip(dims, dims[1:]))
        self.out = EnsembleLinear(members, dims[-1], out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.members, -1, -1)
        for layer in self.hidden:
            x = torch.relu(layer(x))
        return self.out(x)


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging ``target ← (1-τ)·target + τ·source``."""
    torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


class Normalizer:
    """State normalisation ``(s - mean) / std`` with statistics of one dataset (TD3+BC)."""

    def __init__(self, mean: np.ndarray, std: np.ndarray):
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.maximum(np.asarray(std, dtype=np.float32), 1e-3)

    @staticmethod
    def fit(obs: np.ndarray) -> "Normalizer":
        """Statistics of ``obs`` [N, obs_dim]."""
        return Normalizer(obs.mean(axis=0), obs.std(axis=0))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return ((np.asarray(obs, dtype=np.float32) - self.mean) / self.std).astype(np.float32)

    def state(self) -> dict[str, torch.Tensor]:
        """Tensors for a checkpoint."""
        return {"mean": torch.from_numpy(self.mean.copy()), "std": torch.from_numpy(self.std.copy())}

    @staticmethod
    def from_state(state: dict[str, torch.Tensor]) -> "Normalizer":
        """Inverse of :meth:`state`."""
        return Normalizer(state["mean"].numpy(), state["std"].numpy())
