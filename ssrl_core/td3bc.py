"""TD3+BC (Fujimoto & Gu, 2021): the per-task teacher μ_i with twin critics Q_i.

Actor loss ``-λ·Q(s, μ(s)) + (μ(s) - a)²`` with ``λ = α / mean|Q|`` (α = 2.5); critics
by clipped double-Q with target policy smoothing; defaults of the TD3+BC code OER uses. The twin
critics are one batched :class:`~ssrl_core.networks.EnsembleMLP`. An update leaves its
losses on the device (no host round trip); ``float()`` them where they are logged.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn

from ssrl_core.config import TD3BCConfig
from ssrl_core.networks import EnsembleMLP, mlp, soft_update


@dataclass(frozen=True)
class TD3BCLosses:
    """Losses of one update, 0-d tensors on the model's device (actor values: those of the last actor update)."""

    critic: torch.Tensor
    actor: torch.Tensor
    bc: torch.Tensor
    q_mean: torch.Tensor


class TD3BC(nn.Module):
    """Teacher μ_i and critics Q_i for one task (inputs are normalised states)."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: TD3BCConfig = TD3BCConfig(),
                 device: torch.device | str = "cpu"):
        super().__init__()
        self.cfg = cfg
        self.actor = mlp(obs_dim, act_dim, cfg.hidden, nn.Tanh()).to(device)  # initialised on the CPU, then moved
        self.critic = EnsembleMLP(2, obs_dim + act_dim, 1, cfg.hidden).to(device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)
        self.steps = 0
        self._zero = torch.zeros((), device=device)
        self._last = (self._zero, self._zero, self._zero)

    def update(self, obs: torch.Tensor, act: torch.Tensor, rew: torch.Tensor, next_obs: torch.Tensor,
               done: torch.Tensor) -> TD3BCLosses:
        """One gradient step on a batch (rew and done of shape [B])."""
        if self.cfg.alpha == 0:  # behaviour cloning: the critics would not reach the actor
            return self._bc_update(obs, act)
        return self._td3bc_update(obs, act, rew, next_obs, done)

    def _td3bc_update(self, obs: torch.Tensor, act: torch.Tensor, rew: torch.Tensor, next_obs: torch.Tensor,
                      done: torch.Tensor) -> TD3BCLosses:
        """Critic step, and every ``policy_freq`` calls the actor step of ``-λ·Q + BC``."""
        cfg = self.cfg
        with torch.no_grad():
            noise = (torch.randn_like(act) * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
            next_act = (self.actor_target(next_obs) + noise).clamp(-1.0, 1.0)
            target_q = self.critic_target(torch.cat([next_obs, next_act], -1)).min(0).values.squeeze(-1)
            target = rew + cfg.gamma * (1.0 - done) * target_q
        q = self.critic(torch.cat([obs, act], -1)).squeeze(-1)  # [2, B]
        critic_loss = ((q - target) ** 2).mean(1).sum()
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self.steps += 1
        if self.steps % cfg.policy_freq == 0:
            pi = self.actor(obs)
            self.critic.requires_grad_(False)  # the actor step needs no critic weight gradients
            q_pi = self.critic(torch.cat([obs, pi], -1))[0].squeeze(-1)
            lam = cfg.alpha / q_pi.abs().mean().detach().clamp_min(1e-6)
            bc = ((pi - act) ** 2).mean()
            actor_loss = -lam * q_pi.mean() + bc
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.critic.requires_grad_(True)
            self.actor_opt.step()
            soft_update(self.actor_target, self.actor, cfg.tau)
            soft_update(self.critic_target, self.critic, cfg.tau)
            self._last = (actor_loss.detach(), bc.detach(), q_pi.mean().detach())
        return TD3BCLosses(critic_loss.detach(), *self._last)

    def _bc_update(self, obs: torch.Tensor, act: torch.Tensor) -> TD3BCLosses:
        """The update at α = 0: the actor step of :meth:`update` (every ``policy_freq`` calls) without the critics."""
        self.steps += 1
        if self.steps % self.cfg.policy_freq == 0:
            bc = ((self.actor(obs) - act) ** 2).mean()
            self.actor_opt.zero_grad(set_to_none=True)
            bc.backward()
            self.actor_opt.step()
            soft_update(self.actor_target, self.actor, self.cfg.tau)
            self._last = (bc.detach(), bc.detach(), self._zero)
        return TD3BCLosses(self._zero, *self._last)

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """Deterministic action μ(s)."""
        return self.actor(obs)
