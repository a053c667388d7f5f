"""Generative replay (DGR, t-DGR, CRIL share this): replay generated states of earlier tasks.

When task i starts, every earlier task j's generator draws a pool of states (in head
j's normalised space), labelled with the actions of π as it was before task i (head j).
Phase 1 then minimises ``(1 - r)·L_new + r·mean_j (π_j(ŝ) - π_prev_j(ŝ))²``, r being
the method's generated-replay ratio. A subclass provides the generator of one task.
"""

from __future__ import annotations

from typing import Any, Callable

import torch
from torch import nn

from ssrl_core.baselines.base import ContinualMethod, TaskContext, sample
from ssrl_core.networks import mlp
from ssrl_core.policy import MultiHeadPolicy


class StateVAE(nn.Module):
    """A VAE of normalised states (DGR's generator; CRIL's start-state generator)."""

    def __init__(self, dim: int, hidden: int, latent: int = 8):
        super().__init__()
        self.latent = latent
        self.encoder = mlp(dim, 2 * latent, (hidden, hidden))
        self.decoder = mlp(latent, dim, (hidden, hidden))

    def loss(self, x: torch.Tensor) -> torch.Tensor:
        mean, log_std = self.encoder(x).chunk(2, -1)
        log_std = log_std.clamp(-6, 4)
        z = mean + torch.randn_like(mean) * log_std.exp()
        kl = 0.5 * (mean**2 + torch.exp(2 * log_std) - 2 * log_std - 1).sum(-1)
        return ((self.decoder(z) - x) ** 2).sum(-1).mean() + kl.mean()

    @torch.no_grad()
    def sample(self, n: int, gen: torch.Generator) -> torch.Tensor:
        return self.decoder(torch.randn(n, self.latent, generator=gen, device=gen.device))


def vae_state(vae: StateVAE) -> dict[str, Any]:
    """What a checkpoint keeps of a :class:`StateVAE` (its state dimension and weights)."""
    return {"dim": vae.encoder[0].in_features, "weights": vae.state_dict()}


def vae_from_state(saved: dict[str, Any], hidden: int, device: Any = "cpu") -> StateVAE:
    """Inverse of :func:`vae_state`."""
    vae = StateVAE(saved["dim"], hidden)
    vae.load_state_dict(saved["weights"])
    return vae.to(device)


def fit(model: nn.Module, data: torch.Tensor, updates: int, gen: torch.Generator, progress=None, lr: float = 1e-3) -> float:
    """Minimise ``model.loss`` on batches of ``data``; returns the last loss."""
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    loss = torch.zeros((), device=data.device)
    for _ in range(updates):
        loss = model.loss(sample(data, 256, gen))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if progress is not None:
            progress(1)
    return loss.item()


Pools = dict[int, tuple[torch.Tensor, torch.Tensor]]
"""Per earlier task j: states (head j's normalised space) and their targets, π as it was before the task."""


def label_pool(states: torch.Tensor, previous: MultiHeadPolicy, task: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``states`` and head ``task``'s actions on them under ``previous`` (π before the task)."""
    with torch.no_grad():
        return states, previous(states, task)


def pooled_replay(pools: Pools, ctx: TaskContext, term: Callable[[int, torch.Tensor, torch.Tensor], torch.Tensor]) -> torch.Tensor:
    """``Σ_j term(j, ŝ, target)`` over one batch of ``ctx.batch_size`` rows drawn from each pool j (callers divide by
    the number of pools)."""
    total = 0.0
    for j, (states, targets) in pools.items():
        i = torch.randint(len(states), (ctx.batch_size,), generator=ctx.generator, device=states.device)
        total = total + term(j, states[i], targets[i])
    return total


def imitation_error(policy: MultiHeadPolicy, task: int, states: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """``mean (π_task(ŝ) - target)²``: generated replay's term for one earlier task."""
    return ((policy(states, task) - targets) ** 2).mean()


def ratio_mix(new_loss: torch.Tensor, replay: torch.Tensor, pools: int, ratio: float) -> torch.Tensor:
    """DGR's weighting of the new task's loss and the replay summed over ``pools`` earlier tasks:
    (1 − r) · new + r · (their mean), r = ``ratio``."""
    return (1 - ratio) * new_loss + ratio * replay / pools


class GenerativeReplay(ContinualMethod):
    """Base of DGR, t-DGR and CRIL."""

    ratio_field = "dgr_ratio"

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.generators: dict[int, nn.Module] = {}
        self.pools: Pools = {}

    @property
    def ratio(self) -> float:
        return float(getattr(self.cfg.baselines, self.ratio_field))

    def make_generator(self, ctx: TaskContext) -> nn.Module:
        raise NotImplementedError

    def generate(self, task: int, n: int, previous: MultiHeadPolicy, gen: torch.Generator) -> torch.Tensor:
        """``n`` normalised states of earlier task ``task``."""
        raise NotImplementedError

    def train_models(self, ctx: TaskContext) -> dict[str, float]:
        model = self.make_generator(ctx).to(self.device)  # initialised on the CPU, then moved
        loss = fit(model, self.training_data(ctx), self.cfg.baselines.generator_updates, ctx.generator, ctx.progress)
        self.generators[ctx.task] = model
        return {"generator_loss": loss}

    def training_data(self, ctx: TaskContext) -> torch.Tensor:
        return ctx.obs

    def begin_task(self, policy: MultiHeadPolicy, ctx: TaskContext) -> None:
        self.pools = {}
        if ctx.previous is None:
            return
        for j in sorted(self.generators):
            if j < ctx.task:
                states = self.generate(j, self.cfg.baselines.generated_pool, ctx.previous, ctx.generator)
                self.pools[j] = label_pool(states, ctx.previous, j)

    def extra_loss(self, policy: MultiHeadPolicy, ctx: TaskContext, new_loss: torch.Tensor) -> torch.Tensor:
        if not self.pools:
            return new_loss
        replay = pooled_replay(self.pools, ctx, lambda j, s, t: self.replay_term(policy, ctx, j, s, t))
        return ratio_mix(new_loss, replay, len(self.pools), self.ratio)

    def replay_term(self, policy: MultiHeadPolicy, ctx: TaskContext, task: int, states: torch.Tensor,
                    targets: torch.Tensor) -> torch.Tensor:
        return imitation_error(policy, task, states, targets)

    def state(self) -> dict[str, Any]:
        return {"generators": {str(k): g.state_dict() for k, g in self.generators.items()}}

    def load_state(self, state: dict[str, Any]) -> None:
        self.generators = {}
        for k, sd in state["generators"].items():
            model = self.empty_generator()
            model.load_state_dict(sd)
            self.generators[int(k)] = model.to(self.device)

    def empty_generator(self) -> nn.Module:
        raise NotImplementedError


class DGR(GenerativeReplay):
    """Deep generative replay (Shin et al., 2017): a VAE of each task's states."""

    name = "dgr"

    def __init__(self, cfg: Any, obs_dim: int = 0):
        super().__init__(cfg)
        self.obs_dim = obs_dim

    def make_generator(self, ctx: TaskContext) -> nn.Module:
        self.obs_dim = ctx.obs.shape[1]
        return self.empty_generator()

    def empty_generator(self) -> nn.Module:
        return StateVAE(self.obs_dim, self.cfg.baselines.generator_hidden)

    def generate(self, task: int, n: int, previous: MultiHeadPolicy, gen: torch.Generator) -> torch.Tensor:
        return self.generators[task].sample(n, gen)
