"""CRIL (Gao et al., 2021): generated start states rolled out through a learned dynamics model.

Per task, a VAE learns the trajectories' start states and an MLP learns the dynamics
``s' = s + f(s, a)`` (normalised states). When a later task starts, generated start
states are rolled out for ``cril_rollout`` steps with the previous policy's head, and
the visited states are replayed with the previous policy's actions as targets; the
trunk's features of those states are also distilled towards the previous trunk's.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from ssrl_core.baselines.base import TaskContext
from ssrl_core.baselines.generative import GenerativeReplay, StateVAE, fit
from ssrl_core.networks import mlp
from ssrl_core.policy import MultiHeadPolicy


class Dynamics(nn.Module):
    """Deterministic one-step model over normalised states: s' = s + f(s, a)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int):
        super().__init__()
        self.obs_dim = obs_dim
        self.net = mlp(obs_dim + act_dim, obs_dim, (hidden, hidden))

    def forward(self, s: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return s + self.net(torch.cat([s, a], -1))

    def loss(self, batch: torch.Tensor) -> torch.Tensor:
        s, a, s2 = batch[:, : self.obs_dim], batch[:, self.obs_dim:-self.obs_dim], batch[:, -self.obs_dim:]
        return ((self(s, a) - s2) ** 2).sum(-1).mean()


def model_rollout(dynamics: Dynamics, act: Any, s: torch.Tensor, h: int) -> tuple[torch.Tensor, torch.Tensor]:
    """From states ``s`` (normalised), ``h`` steps of a head ``act`` through ``dynamics``: the states reached after
    steps 1..h, shape (n, h, d), and the head's actions at them, (n, h, a). No gradient flows."""
    visited, acts = [], []
    with torch.no_grad():
        a = act(s)
        for _ in range(h):
            s = dynamics(s, a)
            a = act(s)  # the head's action at the state reached: returned, and the next step's
            visited.append(s)
            acts.append(a)
    return torch.stack(visited, 1), torch.stack(acts, 1)


def fit_dynamics(ctx: TaskContext, hidden: int, updates: int, device: Any) -> tuple[Dynamics, float]:
    """CRIL's one-step model of task ``ctx.task`` fitted on its transitions (:func:`start_and_transition_rows`);
    returns it and its last training loss."""
    model = Dynamics(ctx.obs.shape[1], ctx.actions.shape[1], hidden).to(device)
    _, rows = start_and_transition_rows(ctx)
    return model, fit(model, rows, updates, ctx.generator)


def dynamics_state(model: Dynamics) -> dict[str, Any]:
    """What a checkpoint keeps of a :class:`Dynamics` (its sizes and weights)."""
    return {"dims": [model.obs_dim, model.net[0].in_features - model.obs_dim], "weights": model.state_dict()}


def dynamics_from_state(saved: dict[str, Any], hidden: int, device: Any) -> Dynamics:
    """Inverse of :func:`dynamics_state`."""
    model = Dynamics(*saved["dims"], hidden).to(device)
    model.load_state_dict(saved["weights"])
    return model


def start_and_transition_rows(ctx: TaskContext) -> tuple[torch.Tensor, torch.Tensor]:
    """Indices of the trajectories' first states in ``ctx.obs``, and the (s, a, s') rows of :meth:`Dynamics.loss`
    (normalised states; every transition that has its successor inside its trajectory)."""
    lengths = [len(t) for t in ctx.trajectories]
    dev = ctx.obs.device
    starts = torch.as_tensor([sum(lengths[:k]) for k in range(len(lengths))], device=dev)
    ends = torch.cumsum(torch.as_tensor(lengths, device=dev), 0) - 1
    inside = torch.ones(len(ctx.obs), dtype=torch.bool, device=dev)
    inside[ends] = False  # the last state of a trajectory has no successor in ctx.obs
    idx = torch.nonzero(inside).squeeze(1)
    return starts, torch.cat([ctx.obs[idx], ctx.actions[idx], ctx.obs[idx + 1]], -1)


class CRILModel(nn.Module):
    """Start-state generator and dynamics of one task."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int):
        super().__init__()
        self.start = StateVAE(obs_dim, hidden)
        self.dynamics = Dynamics(obs_dim, act_dim, hidden)


class CRIL(GenerativeReplay):
    """Continual RL by imitation of generated rollouts, with feature distillation."""

    name = "cril"
    ratio_field = "cril_ratio"

    def __init__(self, cfg: Any, obs_dim: int = 0, act_dim: int = 0):
        super().__init__(cfg)
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.previous: MultiHeadPolicy | None = None

    def empty_generator(self) -> nn.Module:
        return CRILModel(self.obs_dim, self.act_dim, self.cfg.baselines.generator_hidden)

    def train_models(self, ctx: TaskContext) -> dict[str, float]:
        self.obs_dim, self.act_dim = ctx.obs.shape[1], ctx.actions.shape[1]
        model = self.empty_generator().to(self.device)  # initialised on the CPU, then moved
        starts, rows = start_and_transition_rows(ctx)
        updates = self.cfg.baselines.generator_updates
        start_loss = fit(model.start, ctx.obs[starts], updates, ctx.generator, ctx.progress)
        dyn_loss = fit(model.dynamics, rows, updates, ctx.generator, ctx.progress)
        self.generators[ctx.task] = model
        return {"start_loss": start_loss, "dynamics_loss": dyn_loss}

    def begin_task(self, policy: MultiHeadPolicy, ctx: TaskContext) -> None:
        self.previous = ctx.previous
        super().begin_task(policy, ctx)

    @torch.no_grad()
    def generate(self, task: int, n: int, previous: MultiHeadPolicy, gen: torch.Generator) -> torch.Tensor:
        h = self.cfg.baselines.cril_rollout
        model = self.generators[task]
        s = model.start.sample(-(-n // h), gen)
        visited = []
        for _ in range(h):
            visited.append(s)
            s = model.dynamics(s, previous(s, task))
        return torch.cat(visited)[:n]

    def replay_term(self, policy: MultiHeadPolicy, ctx: TaskContext, task: int, states: torch.Tensor,
                    targets: torch.Tensor) -> torch.Tensor:
        term = super().replay_term(policy, ctx, task, states, targets)
        if self.previous is not None:
            with torch.no_grad():
                old = self.previous.trunk(states)
            term = term + ((policy.trunk(states) - old) ** 2).mean()
        return term
