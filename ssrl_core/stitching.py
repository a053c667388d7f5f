"""Model-based trajectory stitching (Hepburn & Montana; paper Sec. IV-A, Eqs. 1-6).

Components, trained on one task's dataset D_i:

* forward dynamics ensemble p̂(s'|s) (:mod:`ssrl_core.dynamics`, Eqs. 1-2);
* state value V_θ(s), twin networks, TD(0) Bellman error (Eq. 3), minimum of the twins;
* reward generator G_φ(z, s, a, s') trained against a critic D_ψ as a Wasserstein GAN
  (Eqs. 4-5; Lipschitz constraint by gradient penalty);
* inverse dynamics CVAE q_ω1(z|a, s, s'), p_ω2(a|s, s', z) (Eq. 6); the stitching
  action is the decoder's output at the prior mean z = 0.

A *stitching event* at a transition (s, a, s') replaces s' by a dataset state ŝ'
(a start state of another transition, among the ``neighbours`` nearest to s') when
Principle 1 (Eq. 2: min-ensemble likelihood of ŝ' beats the mean likelihood of s')
and Principle 2 (V(ŝ') > V(s')) hold, choosing the candidate of highest V; the new
action comes from the CVAE and the reward from the generator, and the trajectory
continues along ŝ'. A stitched trajectory of the same length replaces its original
only when its return is higher by more than ``improvement`` × |return|; stitched walks
that reach the end of the data before the original length are discarded.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from ssrl_core.config import MBTSConfig
from ssrl_core.device import generator, host, tensor
from ssrl_core.dynamics import GaussianEnsemble, credible, train_ensemble

from ssrl_core.networks import EnsembleMLP, mlp, soft_update
from ssrl_core.selection import Trajectory


class InverseCVAE(nn.Module):
    """Eq. (6): q(z | a, s, s') and p(a | s, s', z), latent 2 × action dim."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int):
        super().__init__()
        self.latent = 2 * act_dim
        self.encoder = mlp(2 * obs_dim + act_dim, 2 * self.latent, (hidden, hidden))
        self.decoder = mlp(2 * obs_dim + self.latent, act_dim, (hidden, hidden), nn.Tanh())

    def loss(self, s: torch.Tensor, a: torch.Tensor, s2: torch.Tensor) -> torch.Tensor:
        mean, log_std = self.encoder(torch.cat([s, s2, a], -1)).chunk(2, -1)
        log_std = log_std.clamp(-4, 15)
        z = mean + torch.randn_like(mean) * log_std.exp()
        recon = self.decoder(torch.cat([s, s2, z], -1))
        kl = 0.5 * (mean**2 + torch.exp(2 * log_std) - 2 * log_std - 1).sum(-1)
        return ((recon - a) ** 2).sum(-1).mean() + 0.5 * kl.mean()

    @torch.no_grad()
    def action(self, s: torch.Tensor, s2: torch.Tensor) -> torch.Tensor:
        """argmax_a p(a | s, s') approximated by decoding the prior mean."""
        return self.decoder(torch.cat([s, s2, torch.zeros(len(s), self.latent, device=s.device)], -1))


class RewardGAN(nn.Module):
    """Eqs. (4)-(5): generator G(z, s, a, s') of (standardised) rewards and critic D(s, a, s', r)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, r_mean: float, r_std: float):
        super().__init__()
        self.z_dim = 2
        self.generator = mlp(self.z_dim + 2 * obs_dim + act_dim, 1, (hidden, hidden))
        self.critic = mlp(2 * obs_dim + act_dim + 1, 1, (hidden, hidden))
        self.r_mean, self.r_std = float(r_mean), float(max(r_std, 1e-6))

    def generate(self, sas: torch.Tensor) -> torch.Tensor:
        z = torch.randn(len(sas), self.z_dim, device=sas.device)
        return self.generator(torch.cat([z, sas], -1)).squeeze(-1)

    @torch.no_grad()
    def reward(self, s: torch.Tensor, a: torch.Tensor, s2: torch.Tensor) -> torch.Tensor:
        """A generated reward r̃ ~ G(z, s, a, s') in the data's units."""
        return self.generate(torch.cat([s, a, s2], -1)) * self.r_std + self.r_mean


@dataclass
class MBTSModels:
    """The trained stitching components of one task (inputs: normalised states)."""

    dynamics: GaussianEnsemble
    """Forward model over raw states."""
    value: EnsembleMLP
    """Twin V over normalised states (as are the CVAE and the GAN)."""
    cvae: InverseCVAE
    gan: RewardGAN
    obs_mean: np.ndarray
    obs_std: np.ndarray
    stats: dict[str, float]

    def state(self) -> dict:
        """Everything needed to rebuild the models (for a checkpoint)."""
        return {
            "dims": [int(self.dynamics.obs_dim), int(self.cvae.decoder[-2].out_features)],
            "dynamics": self.dynamics.state_dict(), "value": self.value.state_dict(),
            "cvae": self.cvae.state_dict(), "gan": self.gan.state_dict(),
            "r_stats": [self.gan.r_mean, self.gan.r_std],
            "obs_mean": torch.as_tensor(self.obs_mean), "obs_std": torch.as_tensor(self.obs_std), "stats": self.stats,
        }

    @property
    def device(self) -> torch.device:
        return self.dynamics.s_mean.device

    @staticmethod
    def from_state(state: dict, cfg: MBTSConfig, device: torch.device = torch.device("cpu")) -> "MBTSModels":
        """Inverse of :meth:`state`, the models on ``device``."""
        obs_dim, act_dim = state["dims"]
        mean, std = state["obs_mean"].numpy(), state["obs_std"].numpy()
        zeros = np.zeros((2, obs_dim))
        dyn = GaussianEnsemble(obs_dim, cfg.dynamics, zeros, zeros)
        dyn.load_state_dict(state["dynamics"])
        value = EnsembleMLP(2, obs_dim, 1, cfg.value_hidden)
        value.load_state_dict(state["value"])
        cvae = InverseCVAE(obs_dim, act_dim, cfg.cvae_hidden)
        cvae.load_state_dict(state["cvae"])
        gan = RewardGAN(obs_dim, act_dim, cfg.gan_hidden, *state["r_stats"])
        gan.load_state_dict(state["gan"])
        return MBTSModels(dyn.to(device), value.to(device), cvae.to(device), gan.to(device), mean, std, dict(state["stats"]))

    def norm(self, obs: np.ndarray) -> torch.Tensor:
        return tensor((obs - self.obs_mean) / self.obs_std, self.device)

    @torch.no_grad()
    def v(self, obs_n: torch.Tensor) -> torch.Tensor:
        """min of the twin V(s)."""
        return self.value(obs_n).min(0).values.squeeze(-1)


def _batches(n: int, size: int, gen: torch.Generator) -> torch.Tensor:
    return torch.randint(n, (size,), generator=gen, device=gen.device)


def train_mbts(trajs: list[Trajectory], cfg: MBTSConfig, seed: int = 0, progress=None,
               device: torch.device = torch.device("cpu")) -> MBTSModels:
    """Phase 2 of Algorithm 1 on ``device``: fit dynamics (Eq. 1), V (Eq. 3), the reward WGAN (Eqs. 4-5), the CVAE (Eq. 6).

    Every model is initialised on the CPU and moved, so the initial weights do not depend on the device."""
    obs = np.concatenate([t.obs for t in trajs])
    act = np.concatenate([t.actions for t in trajs])
    rew = np.concatenate([t.rewards for t in trajs])
    nxt = np.concatenate([t.next_obs for t in trajs])
    done = np.concatenate([t.terminals for t in trajs]).astype(np.float32)
    mean, std = obs.mean(0), np.maximum(obs.std(0), 1e-3)
    gen = generator(device, seed)
    torch.manual_seed(seed)
    dyn, dyn_stats = train_ensemble(obs, nxt, cfg.dynamics, seed, progress, device)
    s, s2 = tensor((obs - mean) / std, device), tensor((nxt - mean) / std, device)
    a, r = tensor(act, device), tensor(rew, device)
    d = torch.as_tensor(done).to(device)
    n = len(obs)

    value = EnsembleMLP(2, obs.shape[1], 1, cfg.value_hidden).to(device)
    value_target = copy.deepcopy(value).requires_grad_(False)
    opt = torch.optim.Adam(value.parameters(), lr=3e-4)
    v_loss = torch.tensor(0.0, device=device)
    for _ in range(cfg.value_updates):
        i = _batches(n, 256, gen)
        with torch.no_grad():
            target = r[i] + cfg.gamma * (1 - d[i]) * value_target(s2[i]).min(0).values.squeeze(-1)
        v_loss = ((value(s[i]).squeeze(-1) - target) ** 2).mean(1).sum()
        opt.zero_grad(set_to_none=True)
        v_loss.backward()
        opt.step()
        soft_update(value_target, value, 0.005)
        if progress is not None:
            progress(1)

    cvae = InverseCVAE(obs.shape[1], act.shape[1], cfg.cvae_hidden).to(device)
    opt = torch.optim.Adam(cvae.parameters(), lr=1e-4)
    c_loss = torch.tensor(0.0, device=device)
    for _ in range(cfg.cvae_updates):
        i = _batches(n, 100, gen)
        c_loss = cvae.loss(s[i], a[i], s2[i])
        opt.zero_grad(set_to_none=True)
        c_loss.backward()
        opt.step()
        if progress is not None:
            progress(1)

    gan = RewardGAN(obs.shape[1], act.shape[1], cfg.gan_hidden, float(r.mean()), float(r.std()) if n > 1 else 1.0).to(device)
    r_std = (r - gan.r_mean) / gan.r_std
    opt_g = torch.optim.Adam(gan.generator.parameters(), lr=1e-4, betas=(0.5, 0.999))
    opt_d = torch.optim.Adam(gan.critic.parameters(), lr=1e-4, betas=(0.5, 0.999))
    g_loss = d_loss = torch.tensor(0.0, device=device)
    for _ in range(cfg.gan_updates):
        for _ in range(5):
            i = _batches(n, 256, gen)
            sas = torch.cat([s[i], a[i], s2[i]], -1)
            with torch.no_grad():
                fake = gan.generate(sas)
            real_score = gan.critic(torch.cat([sas, r_std[i, None]], -1)).mean()
            fake_score = gan.critic(torch.cat([sas, fake[:, None]], -1)).mean()
            eps = torch.rand(len(i), 1, device=device)
            mix = (eps * r_std[i, None] + (1 - eps) * fake[:, None]).requires_grad_(True)
            grad = torch.autograd.grad(gan.critic(torch.cat([sas, mix], -1)).sum(), mix, create_graph=True)[0]
            # Eq. (5) as a minimisation: the critic scores data high and generated rewards low.
            d_loss = fake_score - real_score + 10.0 * ((grad.norm(dim=-1) - 1) ** 2).mean()
            opt_d.zero_grad(set_to_none=True)
            d_loss.backward()
            opt_d.step()
        i = _batches(n, 256, gen)
        sas = torch.cat([s[i], a[i], s2[i]], -1)
        g_loss = -gan.critic(torch.cat([sas, gan.generate(sas)[:, None]], -1)).mean()  # Eq. (4)
        opt_g.zero_grad(set_to_none=True)
        g_loss.backward()
        opt_g.step()
        if progress is not None:
            progress(1)
    stats = {**{f"dynamics_{k}": v for k, v in dyn_stats.items()}, "value_loss": v_loss.item(),
             "cvae_loss": c_loss.item(), "critic_loss": d_loss.item(), "generator_loss": g_loss.item()}
    return MBTSModels(dyn, value, cvae, gan, mean, std, stats)


@dataclass
class StitchResult:
    """The augmented dataset D̂_i and what stitching did."""

    trajectories: list[Trajectory]
    events: int
    replaced: int
    return_before: float
    return_after: float
    checks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    """(s, ŝ', s') of every accepted stitching event, for auditing Principles 1-2."""


@torch.no_grad()
def _stitch_table(trajs: list[Trajectory], models: MBTSModels, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For every transition, the best admissible stitch target (or -1), its action and reward."""
    obs = np.concatenate([t.obs for t in trajs])
    nxt = np.concatenate([t.next_obs for t in trajs])
    lengths = np.array([len(t) for t in trajs])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    successor = np.arange(len(obs)) + 1
    successor[starts + lengths - 1] = -1
    s, s2 = models.norm(obs), models.norm(nxt)
    dev = models.device
    raw = tensor(obs, dev)  # the dynamics model normalises internally
    raw_next = tensor(nxt, dev)
    k = min(k, len(obs) - 1)
    target = np.full(len(obs), -1)
    if k < 1:
        return target, np.zeros((len(obs), trajs[0].actions.shape[1])), np.zeros(len(obs)), successor
    v_orig = models.v(s2)
    v_all = models.v(s)
    for lo in range(0, len(obs), 2048):
        hi = min(lo + 2048, len(obs))
        dist = torch.cdist(s2[lo:hi], s)
        nbr = dist.topk(k + 1, largest=False).indices  # [b, k+1]
        rows = torch.arange(lo, hi, device=dev)
        valid = nbr != torch.as_tensor(successor[lo:hi]).to(dev)[:, None]
        valid &= nbr != rows[:, None]
        b, kk = nbr.shape
        admissible = valid & (v_all[nbr] > v_orig[rows, None])  # Principle 2 first: it is cheap
        r_idx, c_idx = admissible.nonzero(as_tuple=True)
        if len(r_idx):  # Principle 1 (Eq. 2) only where Principle 2 holds
            ok = credible(models.dynamics, raw[rows[r_idx]], raw[nbr[r_idx, c_idx]], raw_next[rows[r_idx]])
            admissible[r_idx[~ok], c_idx[~ok]] = False
        score = torch.where(admissible, v_all[nbr], torch.full_like(v_all[nbr], -torch.inf))
        best = score.argmax(1)
        has = admissible.any(1)
        target[lo:hi] = host(torch.where(has, nbr[torch.arange(b, device=dev), best], torch.full_like(best, -1)))
    act = np.zeros((len(obs), trajs[0].actions.shape[1]), dtype=np.float64)
    rew = np.zeros(len(obs))
    idx = np.flatnonzero(target >= 0)
    if len(idx):
        a_new = models.cvae.action(s[idx], s[target[idx]])
        act[idx] = host(a_new)
        rew[idx] = host(models.gan.reward(s[idx], a_new, s[target[idx]]))
    return target, act, rew, successor


def _walk(start: int, length: int, table, obs, act, rew, nxt, term) -> tuple[Trajectory, list[int]] | None:
    target, s_act, s_rew, successor = table
    cur, rows, events, seen = start, [], [], set()
    for _ in range(length):
        seen.add(cur)
        j = int(target[cur])
        if j >= 0 and j not in seen:
            rows.append((obs[cur], s_act[cur], s_rew[cur], obs[j], False))
            events.append(cur)
            cur = j
            continue
        rows.append((obs[cur], act[cur], rew[cur], nxt[cur], bool(term[cur])))
        if term[cur]:
            break
        cur = int(successor[cur])
        if cur < 0:
            if len(rows) < length:
                return None
            break
    if not events:
        return None
    o, a, r, n2, d = (np.array(x) for x in zip(*rows))
    return Trajectory(o, a, r, n2, d.astype(bool), stitched=True), events


def stitch(trajs: list[Trajectory], models: MBTSModels, cfg: MBTSConfig) -> StitchResult:
    """Phase 3 of Algorithm 1, first half: enhance D_i into D̂_i by stitching events."""
    before = float(np.mean([t.ret for t in trajs]))
    current = list(trajs)
    events = replaced = 0
    checks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for _ in range(cfg.iterations):
        table = _stitch_table(current, models, cfg.neighbours)
        obs = np.concatenate([t.obs for t in current])
        act = np.concatenate([t.actions for t in current])
        rew = np.concatenate([t.rewards for t in current])
        nxt = np.concatenate([t.next_obs for t in current])
        term = np.concatenate([t.terminals for t in current])
        starts = np.concatenate([[0], np.cumsum([len(t) for t in current])[:-1]])
        changed = 0
        new = []
        for tr, start in zip(current, starts):
            walked = _walk(int(start), len(tr), table, obs, act, rew, nxt, term)
            if walked is not None and (len(walked[0]) == len(tr) or walked[0].terminals[-1]):
                cand, at = walked
                if cand.ret > tr.ret + cfg.improvement * abs(tr.ret):
                    new.append(cand)
                    changed += 1
                    events += len(at)
                    checks.extend((obs[i], obs[table[0][i]], nxt[i]) for i in at)
                    continue
            new.append(tr)
        current = new
        replaced += changed
        if changed == 0:
            break
    return StitchResult(current, events, replaced, before, float(np.mean([t.ret for t in current])), checks)
