"""t-DGR (Yue et al., 2024): a diffusion model of trajectory segments, conditioned on the timestep.

Per task, a DDPM (ε-prediction, linear β schedule) learns segments of ``tdgr_horizon``
consecutive normalised states, conditioned on the segment's start time in the episode
(as a fraction of the horizon). Generated segments give the replayed states, labelled
by the previous policy (see :mod:`ssrl_core.baselines.generative`).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from ssrl_core.baselines.base import TaskContext
from ssrl_core.baselines.generative import GenerativeReplay
from ssrl_core.networks import mlp
from ssrl_core.policy import MultiHeadPolicy


class SegmentDiffusion(nn.Module):
    """ε_θ(x_k, k, t) over flattened segments x of ``horizon`` states."""

    def __init__(self, obs_dim: int, horizon: int, hidden: int, steps: int):
        super().__init__()
        self.obs_dim, self.horizon, self.steps = obs_dim, horizon, steps
        self.net = mlp(obs_dim * horizon + 2, obs_dim * horizon, (hidden, hidden, hidden))
        betas = torch.linspace(1e-4, 0.05, steps)
        self.register_buffer("betas", betas)
        self.register_buffer("alpha_bar", torch.cumprod(1 - betas, 0))

    def _eps(self, x: torch.Tensor, k: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([x, (k.float() / self.steps)[:, None], t[:, None]], -1))

    def loss(self, batch: torch.Tensor) -> torch.Tensor:
        x0, t = batch[:, :-1], batch[:, -1]
        k = torch.randint(self.steps, (len(x0),), device=x0.device)
        noise = torch.randn_like(x0)
        ab = self.alpha_bar[k][:, None]
        return ((self._eps(ab.sqrt() * x0 + (1 - ab).sqrt() * noise, k, t) - noise) ** 2).mean()

    @torch.no_grad()
    def sample(self, t: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        """Segments [n, horizon, obs_dim] for start times ``t`` (fractions of the horizon)."""
        x = torch.randn(len(t), self.obs_dim * self.horizon, generator=gen, device=gen.device)
        for k in reversed(range(self.steps)):
            kk = torch.full((len(t),), k, device=x.device)
            beta, ab = self.betas[k], self.alpha_bar[k]
            eps = self._eps(x, kk, t)
            x = (x - beta / (1 - ab).sqrt() * eps) / (1 - beta).sqrt()
            if k > 0:
                x = x + beta.sqrt() * torch.randn(x.shape, generator=gen, device=gen.device)
        return x.reshape(len(t), self.horizon, self.obs_dim)


class TDGR(GenerativeReplay):
    """Trajectory-based deep generative replay."""

    name = "t-dgr"
    ratio_field = "tdgr_ratio"

    def __init__(self, cfg: Any, obs_dim: int = 0):
        super().__init__(cfg)
        self.obs_dim = obs_dim

    def empty_generator(self) -> nn.Module:
        b = self.cfg.baselines
        return SegmentDiffusion(self.obs_dim, b.tdgr_horizon, b.generator_hidden, b.diffusion_steps)

    def make_generator(self, ctx: TaskContext) -> nn.Module:
        self.obs_dim = ctx.obs.shape[1]
        return self.empty_generator()

    def training_data(self, ctx: TaskContext) -> torch.Tensor:
        """Rows: a flattened segment of normalised states, then its start time / horizon."""
        h = self.cfg.baselines.tdgr_horizon
        rows, offset = [], 0  # ctx.obs and ctx.trajectories are both in file order
        for tr in ctx.trajectories:
            n = len(tr)
            states = ctx.obs[offset: offset + n]
            offset += n
            for s in range(0, n - h + 1, max(1, h // 2)):
                rows.append(torch.cat([states[s: s + h].reshape(-1), torch.tensor([s / ctx.max_episode_steps], device=states.device)]))
        if not rows:
            raise ValueError(f"t-DGR needs trajectories of at least {h} steps")
        return torch.stack(rows)

    def generate(self, task: int, n: int, previous: MultiHeadPolicy, gen: torch.Generator) -> torch.Tensor:
        h = self.cfg.baselines.tdgr_horizon
        segments = self.generators[task].sample(torch.rand(-(-n // h), generator=gen, device=gen.device), gen)
        return segments.reshape(-1, segments.shape[-1])[:n]
