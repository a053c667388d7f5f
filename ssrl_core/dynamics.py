"""Forward dynamics for trajectory stitching: a batched Gaussian ensemble (paper Eqs. 1-2).

Each member predicts a diagonal Gaussian over the normalised state change
``(s' - s - μ_Δ) / σ_Δ`` from the normalised state; all members train together in one
batched network (:class:`~ssrl_core.networks.EnsembleMLP`) on their own shuffles of
the data, with a held-out split for early stopping; the best ``elites`` members are kept.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch
from torch import nn

from ssrl_core.config import DynamicsConfig
from ssrl_core.device import generator, host, tensor
from ssrl_core.networks import EnsembleMLP

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class GaussianEnsemble(nn.Module):
    """p̂_ξ^i(s' | s) for i in the ensemble."""

    def __init__(self, obs_dim: int, cfg: DynamicsConfig, obs: np.ndarray, next_obs: np.ndarray):
        super().__init__()
        self.cfg = cfg
        self.obs_dim = obs_dim
        delta = next_obs - obs
        self.register_buffer("s_mean", torch.tensor(obs.mean(0), dtype=torch.float32))
        self.register_buffer("s_std", torch.tensor(np.maximum(obs.std(0), 1e-3), dtype=torch.float32))
        self.register_buffer("d_mean", torch.tensor(delta.mean(0), dtype=torch.float32))
        self.register_buffer("d_std", torch.tensor(np.maximum(delta.std(0), 1e-3), dtype=torch.float32))
        self.net = EnsembleMLP(cfg.members, obs_dim, 2 * obs_dim, cfg.hidden)
        self.register_buffer("elite_idx", torch.arange(min(cfg.elites, cfg.members)))

    def _target(self, obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        return (next_obs - obs - self.d_mean) / self.d_std

    def predict(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and log-std of every member, [E, B, obs_dim] each (normalised change)."""
        out = self.net((obs - self.s_mean) / self.s_std)
        mean, log_std = out.split(self.obs_dim, dim=-1)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def nll(self, obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """Eq. (1) per member, [E]: (μ - s')ᵀ Σ⁻¹ (μ - s') + log|Σ|, averaged over the batch."""
        mean, log_std = self.predict(obs)
        y = self._target(obs, next_obs)
        return (((mean - y) ** 2) * torch.exp(-2 * log_std) + 2 * log_std).sum(-1).mean(-1)

    @torch.no_grad()
    def log_likelihood(self, obs: torch.Tensor, next_obs: torch.Tensor) -> torch.Tensor:
        """log p̂^i(s' | s) of the elite members, [E_elite, B]."""
        mean, log_std = self.predict(obs)
        mean, log_std = mean[self.elite_idx], log_std[self.elite_idx]
        y = self._target(obs, next_obs)
        z = (y - mean) * torch.exp(-log_std)
        return (-0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


def credible(ensemble: GaussianEnsemble, obs: torch.Tensor, candidate: torch.Tensor, original: torch.Tensor) -> torch.Tensor:
    """Principle 1 / Eq. (2): min_i p̂^i(ŝ'|s) > mean_i p̂^i(s'|s), per row (likelihoods, not logs)."""
    cand = ensemble.log_likelihood(obs, candidate).min(0).values
    orig = ensemble.log_likelihood(obs, original)
    orig_mean = torch.logsumexp(orig, 0) - math.log(orig.shape[0])
    return cand > orig_mean


def train_ensemble(obs: np.ndarray, next_obs: np.ndarray, cfg: DynamicsConfig, seed: int = 0,
                   progress=None, device: torch.device = torch.device("cpu")) -> tuple[GaussianEnsemble, dict[str, float]]:
    """Fit the ensemble by Eq. (1) with early stopping on ``device``; returns it and training statistics."""
    gen = generator(device, seed)
    torch.manual_seed(seed)
    n = len(obs)
    perm = torch.randperm(n, generator=gen, device=device)
    n_hold = max(1, int(n * cfg.holdout)) if n > 10 else 0
    hold, train = perm[:n_hold], perm[n_hold:]
    o, no = tensor(obs, device), tensor(next_obs, device)
    model = GaussianEnsemble(obs.shape[1], cfg, obs[host(train)], next_obs[host(train)]).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, fused=True)
    best = torch.full((cfg.members,), float("inf"), device=device)
    best_state = copy.deepcopy(model.state_dict())
    stale, updates = 0, 0
    for updates in range(1, cfg.max_updates + 1):
        idx = train[torch.randint(len(train), (cfg.members, cfg.batch_size), generator=gen, device=device)]
        mean, log_std = model.predict(o[idx])  # [E, B, d]: each member its own batch
        y = model._target(o[idx], no[idx])
        loss = ((((mean - y) ** 2) * torch.exp(-2 * log_std) + 2 * log_std).sum(-1).mean(-1)).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if progress is not None:
            progress(1)
        if n_hold and (updates % cfg.eval_every == 0 or updates == cfg.max_updates):
            with torch.no_grad():
                held = model.nll(o[hold], no[hold])
            improved = held < best
            if improved.any():
                best = torch.where(improved, held, best)
                state = model.state_dict()
                for key, value in state.items():
                    if key.startswith("net."):
                        best_state[key][improved] = value[improved]
                stale = 0
            else:
                stale += 1
                if stale >= cfg.patience:
                    break
    if n_hold:
        elite_idx = torch.argsort(best)[: cfg.elites]
        best_state["elite_idx"] = elite_idx.sort().values
        model.load_state_dict(best_state)
    return model, {"updates": updates, "holdout_nll": float(best[model.elite_idx].mean()) if n_hold else float("nan")}
