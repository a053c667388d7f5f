"""Rehearsal methods: SS-RL (MBTS + PCA selection), its ablations, and Vanilla ER.

All keep a buffer B_i of trajectories per task that Eq. (13) replays; they differ in
how B_i is chosen (paper Sec. V-C): SS-RL stitches D_i into D̂_i and picks the most
mutually dissimilar trajectories among the top-2m by return; ``ss-rl-no-pca`` picks
the top-n by return of D_i ∪ D̂_i; ``ss-rl-no-mbts`` applies PCA selection to D_i;
Vanilla ER draws trajectories of D_i uniformly. ``ss-rl-coverage`` is not the paper's:
a separately named variant that stitches as SS-RL and keeps one trajectory per PCA k-means
cluster of D_i ∪ D̂_i (the best by return), because SS-RL's buffers were measured to cover
their task's data worse than random ones (README, *Replay diagnostics*). ``ss-rl-anchored``,
not the paper's either, is SS-RL with EWC's penalty on the trunk added to Eq. (13), because
on cheetah-vel M an old head's error off its buffer was measured to grow with every later
task while its error on the buffer stayed put, and EWC's anchored trunk held it
(README, *Table II on cheetah-vel M*). ``ss-rl-ownpath``, not the paper's either, keeps
SS-RL's selected trajectories but gives half of each one's states to the states the task's
own head reaches when it acts from them, rolled out a few steps through a learned dynamics
model (CRIL's), so that B_i's μ_i labels also lie where the head goes: over every
diagnosed trial, an old head's error against μ_j on its own path followed its return more
closely than its error on B_j or D_j (README, *Where the goal stands*). ``ss-rl-jitter``, not the
paper's either, keeps SS-RL's buffer and Eq. (13) unchanged and adds DGR's self-distillation on states
spread around B_j, labelled by π before the task: on cheetah-vel M an old head's error off its buffer
grew with every later task while its error on the buffer stayed put, a larger buffer that lay nearer
the rest of D_j lowered that error at every step of Table IV and the forgetting from end to end, and DGR, which
holds π on generated states spread over D_j, was resolved above SS-RL (README, *Table IV on cheetah-vel M*).
``ss-rl-jitter-no-mbts``, not the paper's either, is ``ss-rl-jitter`` without stitching (B_i selected by PCA
from D_i, as ``ss-rl-no-mbts``): w/o MBTS was above SS-RL by its mean on all three families' M data and on
walker-dir M-R, stitching changed neither the buffers' coverage of D_j nor the old heads' error growth off
them on walker-dir M-R, and it took three quarters of an SS-RL trial's time there (README, *Table III on
walker-dir M-R on the same machine*). Measured since: level with ``ss-rl-jitter`` on walker-dir M-R, and resolved
below it on cheetah-vel M-R, where stitching replaces most of some tasks' trajectories (README, *The
jittered-replay variant without stitching on walker-dir M-R*; *cheetah-vel M-R on one machine with one teacher set*).
``ss-rl-jitter-mix``, not the paper's either, is ``ss-rl-jitter`` with its hold weighted as DGR weighs its generated
replay, (1 − r) · Eq. (13) + r · hold with DGR's r: on the old AMD machine's cheetah-vel M, the three baselines that hold
old heads on generated states at r = 0.85-0.9 lost head 0 by 88-203 (CRIL, t-DGR, DGR) where ``ss-rl-jitter``, at λ_r = 1,
lost 274 and SS-RL 484. Measured since (seeds 0-2): level with ``ss-rl-jitter`` on cheetah-vel M, walker-dir M and
ant-dir M-R, and over 20 new episodes per head on ant-dir M-R resolved below it, by its newest head (README, *The
jittered hold at DGR's weight*).
``ss-rl-vaehold``, not the paper's either, holds each old head as ``ss-rl-jitter`` does, at its weight, on states drawn
from DGR's generator of D_j (a VAE of the task's states) instead of jittered ones: on the old AMD machine's cheetah-vel M
the hold's weight was measured not to be why CRIL and t-DGR keep head 0 better than ``ss-rl-jitter`` (``ss-rl-jitter-mix``
above); the states held, generated from each earlier task's data, are the other difference (README, *The jittered
hold at DGR's weight*). Measured since (seeds 0-2): level with ``ss-rl-jitter`` on cheetah-vel M, walker-dir M and
ant-dir M-R, head 0 on cheetah-vel M lost as before; its generated states lie no nearer D_j than the jittered ones
(README, *The old heads held on generated states*).
``ss-rl-simhold`` is a diagnostic, not a method: it reads the simulator while it learns, so it is not offline. It
holds each old head as ``ss-rl-jitter`` does, at its weight, on the states that head visits itself in MuJoCo, drawn
again when each task starts: ``ss-rl-pathhold`` (below) reached such states through a learned model and was measured
about 4 normalised units off head 0's own path on cheetah-vel M, so this row asks whether the hold keeps an old head's
return when its states are the head's own path exactly (README, *The old heads held on their own simulator paths*).
``ss-rl-simhold-mix`` weighs that hold as DGR weighs its replay. Measured since (seeds 0-2): on cheetah-vel M head 0 still loses its return under both (298.4
and 193.4 of it), while its actions along its own path change a fifth to an eighth as much as under ``ss-rl-vaehold``;
on ant-dir M-R ``ss-rl-simhold`` forgets resolved less than SS-RL and not less than ``ss-rl-jitter``.
``ss-rl-pathhold``, not the paper's either, holds each old head as ``ss-rl-jitter`` does, on the states its own actions
reach from B_j through a learned one-step model instead of jittered ones: on cheetah-vel M the old heads' error on their
own paths followed their final returns more closely than any other error measured, and across the trunk-anchor rows a
head 0 that kept its error over D_0 still lost its return (README, *A weaker trunk anchor on cheetah-vel M on the Zen 4
machine*). Measured since: level with SS-RL on cheetah-vel M; the hold acts on the model paths, but head 0's own MuJoCo
path lies about 4 normalised units from them and from B_0 (README, *The own-path hold variant, and every cheetah-vel M
row over 20 new episodes, on the Zen 4 machine*).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from ssrl_core.baselines.base import ContinualMethod, TaskContext
from ssrl_core.baselines.cril import Dynamics, dynamics_from_state, dynamics_state, fit_dynamics, model_rollout
from ssrl_core.baselines.ewc import AnchoredTrunk
from ssrl_core.baselines.generative import (Pools, StateVAE, fit, imitation_error, label_pool, pooled_replay, ratio_mix,
                                            vae_from_state, vae_state)
from ssrl_core.device import host, tensor
from ssrl_core.evaluate import visited_states
from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.selection import Trajectory, coverage_select, nearest_distance, pca_select, random_select, top_return
from ssrl_core.stitching import MBTSModels, stitch, train_mbts


class Rehearsal(ContinualMethod):
    """Shared part: Eq. (13) replay over stored buffers; subclasses choose B_i."""

    rehearsal = True
    stitches = False

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.models: MBTSModels | None = None

    def train_models(self, ctx: TaskContext) -> dict[str, float]:
        if not self.stitches:
            return {}
        m = self.cfg.mbts
        self.models = train_mbts(ctx.trajectories, m, ctx.seed, ctx.progress, self.device)
        return dict(self.models.stats)

    def build_memory(self, policy: MultiHeadPolicy, ctx: TaskContext) -> tuple[list[Trajectory], list[int], dict[str, float]]:
        pool, stats = ctx.trajectories, {}
        if self.stitches and self.models is not None:
            result = stitch(ctx.trajectories, self.models, self.cfg.mbts)
            pool = ctx.trajectories + [t for t in result.trajectories if t.stitched]  # D_i ∪ D̂_i
            stats = {"events": result.events, "replaced": result.replaced, "trajectories": len(ctx.trajectories),
                     "return_D": result.return_before, "return_D_hat": result.return_after, **self.models.stats}
            self.models = None
        return pool, self.choose(pool, ctx), stats

    def choose(self, pool: list[Trajectory], ctx: TaskContext) -> list[int]:
        raise NotImplementedError

    def state(self) -> dict[str, Any]:
        return {"mbts": self.models.state() if self.models is not None else None}

    def load_state(self, state: dict[str, Any]) -> None:
        self.models = MBTSModels.from_state(state["mbts"], self.cfg.mbts, self.device) if state.get("mbts") else None


class SSRL(Rehearsal):
    """SS-RL: stitched data, PCA-diverse selection among the top-2m by return."""

    name = "ss-rl"
    stitches = True

    def choose(self, pool: list[Trajectory], ctx: TaskContext) -> list[int]:
        c = self.cfg
        return pca_select(pool, c.buffer_size, c.candidates, c.pca_steps, c.pca_components, ctx.seed)


class SSRLCoverage(Rehearsal):
    """Variant (not the paper's): stitched data, one best-return trajectory per PCA k-means cluster."""

    name = "ss-rl-coverage"
    stitches = True

    def choose(self, pool: list[Trajectory], ctx: TaskContext) -> list[int]:
        c = self.cfg
        return coverage_select(pool, c.buffer_size, c.pca_steps, c.pca_components, ctx.seed)


class SSRLAnchored(AnchoredTrunk, SSRL):
    """Variant (not the paper's): SS-RL, plus EWC's Fisher penalty on the trunk (same λ and samples as ``ewc``)."""

    name = "ss-rl-anchored"


class SSRLOwnPath(SSRL):
    """Variant (not the paper's): SS-RL's buffer, half of whose states are the head's own model rollouts.

    Phase 2 also fits CRIL's one-step model s' = s + f(s, a) on D_i (same width and updates,
    ``generator_hidden`` and ``generator_updates``). Phase 3 selects B_i as SS-RL does (stitching,
    Eqs. 7-11); then, per selected trajectory of L states, it keeps the states at even steps and
    replaces the others by the head's own path: from every ``2h``-th state (h = ``cril_rollout``),
    π_i acts for h steps in the model, and the h states it reaches are stored. B_i keeps L states
    per trajectory, as SS-RL's; its targets are μ_i on every stored state, as SS-RL's (Eq. 13). With
    ``replay_target="data"`` the model states' stored actions are the head's own.
    """

    name = "ss-rl-ownpath"

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.dynamics: Dynamics | None = None

    def train_models(self, ctx: TaskContext) -> dict[str, float]:
        stats = super().train_models(ctx)
        b = self.cfg.baselines
        self.dynamics, loss = fit_dynamics(ctx, b.generator_hidden, b.generator_updates, self.device)
        return {**stats, "ownpath_dynamics_loss": loss}

    def build_memory(self, policy: MultiHeadPolicy, ctx: TaskContext) -> tuple[list[Trajectory], list[int], dict[str, float]]:
        pool, chosen, stats = super().build_memory(policy, ctx)
        assert self.dynamics is not None, "phase 2 fits the dynamics model before phase 3"
        kept = [self.own_path(pool[c], policy, ctx.task) for c in chosen]
        model_states = sum(len(t) for t in kept) - sum((len(pool[c]) + 1) // 2 for c in chosen)
        self.dynamics = None
        return pool + kept, list(range(len(pool), len(pool) + len(kept))), {**stats, "ownpath_model_states": model_states}

    @torch.no_grad()
    def own_path(self, traj: Trajectory, policy: MultiHeadPolicy, task: int) -> Trajectory:
        """``traj``'s even-step states, then the head's model rollouts from every 2h-th state (L states in all).

        Only states and actions go into B_i, so the result is not a run of consecutive transitions: its rewards
        are zero and its ``next_obs`` repeat its states."""
        assert self.dynamics is not None
        h, n = self.cfg.baselines.cril_rollout, len(traj)
        norm = policy.normalizers[task]
        s = tensor(norm(traj.obs[::2 * h]), self.device)
        visited, acts = model_rollout(self.dynamics, lambda x: policy(x, task), s, h)
        model = host(visited.reshape(-1, s.shape[1])) * norm.std + norm.mean  # raw states
        model_acts = host(acts.reshape(-1, traj.actions.shape[1]))
        even = (n + 1) // 2
        obs = np.concatenate([traj.obs[::2], model[: n - even].astype(traj.obs.dtype)])
        actions = np.concatenate([traj.actions[::2], model_acts[: n - even].astype(traj.actions.dtype)])
        zeros = np.zeros(len(obs), dtype=traj.rewards.dtype)
        return Trajectory(obs, actions, zeros, obs, zeros.astype(bool))

    def state(self) -> dict[str, Any]:
        return {**super().state(), "ownpath": None if self.dynamics is None else dynamics_state(self.dynamics)}

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        saved = state.get("ownpath")
        self.dynamics = dynamics_from_state(saved, self.cfg.baselines.generator_hidden, self.device) if saved else None


def jitter_sigma(data: np.ndarray, buffer: np.ndarray) -> float:
    """``ss-rl-jitter``'s noise scale σ = c / √d: c the mean distance from a state of ``data`` (D_j) to its nearest state
    of ``buffer`` (B_j), normalised states of dimension d, so that N(0, σ² I) moves a state about c."""
    return nearest_distance(data, buffer) / math.sqrt(buffer.shape[1])


class HeldOldHeads(SSRL):
    """SS-RL, plus each old head j held to π as it was before the task on a pool of states per earlier task: phase 1
    minimises Eq. (13) unchanged plus λ_r · mean_j (π_j(s̃) - π_prev_j(s̃))², one batch per earlier task (DGR's labels,
    SS-RL's weight). When a task starts, each earlier task j that :meth:`held` names draws its pool from B_j's states
    (:meth:`draw`, the subclass's)."""

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.pools: Pools = {}

    def held(self) -> dict[int, Any]:
        """Per finished task j: what its pool is drawn with."""
        raise NotImplementedError

    def draw(self, task: int, kept: Any, states: torch.Tensor, ctx: TaskContext) -> tuple[torch.Tensor, torch.Tensor]:
        """Pool of earlier task ``task`` (states and π_prev's actions on them) from ``kept`` and B_task's normalised
        ``states``."""
        raise NotImplementedError

    def begin_task(self, policy: MultiHeadPolicy, ctx: TaskContext) -> None:
        self.pools = {}
        if ctx.previous is None:
            return
        assert ctx.buffers is not None, "phase 1 passes the stored buffers"
        for j, kept in sorted(self.held().items()):
            if j < ctx.task:
                self.pools[j] = self.draw(j, kept, tensor(policy.normalizers[j](ctx.buffers[j][0]), self.device), ctx)

    def extra_loss(self, policy: MultiHeadPolicy, ctx: TaskContext, new_loss: torch.Tensor) -> torch.Tensor:
        if not self.pools:
            return new_loss
        held = pooled_replay(self.pools, ctx, lambda j, s, t: imitation_error(policy, j, s, t))
        return self.mix(new_loss, held, len(self.pools))

    def mix(self, new_loss: torch.Tensor, held: torch.Tensor, pools: int) -> torch.Tensor:
        """Eq. (13)'s loss and the hold summed over ``pools`` earlier tasks: Eq. (13) + λ_r · (their mean), SS-RL's
        weight."""
        return new_loss + self.cfg.lambda_r * held / pools


class SSRLJitter(HeldOldHeads):
    """Variant (not the paper's): SS-RL, and each old head held to π before the task on states around B_j.

    Phase 3 selects B_i as SS-RL does (stitching, Eqs. 7-11) and keeps a noise scale σ_i = c_i / √d, c_i the
    mean distance from a state of D_i to its nearest state of B_i (normalised states, S_i) and d the state's
    dimension: Gaussian noise N(0, σ_i² I) moves a state about c_i, so the jittered states lie
    about as far from B_i as D_i's own states do (nothing is tuned). When task k starts, each earlier task j
    draws ``generated_pool`` states s̃ = s + ε (s uniform over S_j, ε ~ N(0, σ_j² I)), labelled by π as it
    was before task k (head j), as DGR labels its generated states. Phase 1 minimises Eq. (13) unchanged plus
    λ_r · mean_j (π_j(s̃) - π_prev_j(s̃))², one batch per earlier task. It stores nothing beyond B_j and σ_j.
    """

    name = "ss-rl-jitter"

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.sigmas: dict[int, float] = {}
        """Per finished task j: σ_j (B_j itself is the loop's, ``ctx.buffers``)."""

    def build_memory(self, policy: MultiHeadPolicy, ctx: TaskContext) -> tuple[list[Trajectory], list[int], dict[str, float]]:
        pool, chosen, stats = super().build_memory(policy, ctx)
        states = policy.normalizers[ctx.task](np.concatenate([pool[c].obs for c in chosen]))
        sigma = jitter_sigma(host(ctx.obs), states)
        self.sigmas[ctx.task] = sigma
        return pool, chosen, {**stats, "jitter_sigma": sigma}

    def held(self) -> dict[int, float]:
        return self.sigmas

    def draw(self, task: int, kept: float, states: torch.Tensor, ctx: TaskContext) -> tuple[torch.Tensor, torch.Tensor]:
        n = self.cfg.baselines.generated_pool
        i = torch.randint(len(states), (n,), generator=ctx.generator, device=states.device)
        noise = torch.randn(n, states.shape[1], generator=ctx.generator, device=states.device)
        return label_pool(states[i] + kept * noise, ctx.previous, task)

    def state(self) -> dict[str, Any]:
        return {**super().state(), "jitter": {str(j): {"sigma": sigma} for j, sigma in self.sigmas.items()}}

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        self.sigmas = {int(j): float(a["sigma"]) for j, a in state.get("jitter", {}).items()}


class SSRLJitterMix(SSRLJitter):
    """Variant (not the paper's): ``ss-rl-jitter``, its hold weighted as DGR weighs its generated replay.

    Everything is ``ss-rl-jitter``'s (B_i, σ_i, the jittered pools labelled by π before the task) but the weight:
    phase 1 minimises (1 − r) · Eq. (13) + r · mean_j (π_j(s̃) − π_prev_j(s̃))² with r = ``dgr_ratio`` (0.85, DGR's
    own), where ``ss-rl-jitter`` adds the hold at λ_r = 1 beside Eq. (13). Relative to Eq. (13) the hold weighs
    r / (1 − r) ≈ 5.7 times as much. Eq. (13) itself (its replay of B_j at λ_r included) is unchanged.
    """

    name = "ss-rl-jitter-mix"

    def mix(self, new_loss: torch.Tensor, held: torch.Tensor, pools: int) -> torch.Tensor:
        return ratio_mix(new_loss, held, pools, self.cfg.baselines.dgr_ratio)


class SSRLVAEHold(HeldOldHeads):
    """Variant (not the paper's): SS-RL, and each old head held to π before the task on states generated from D_j.

    Phase 2 also fits DGR's generator, a VAE of task i's normalised states D_i (:class:`StateVAE`, DGR's width, latent
    size and updates, ``generator_hidden`` and ``generator_updates``), kept per task. Phase 3 selects B_i as SS-RL does
    (stitching, Eqs. 7-11). When task k starts, each earlier task j's VAE draws ``generated_pool`` states, labelled by π
    as it was before task k (head j), as DGR draws and labels them; phase 1 minimises Eq. (13) unchanged plus
    λ_r · mean_j (π_j(ŝ) − π_prev_j(ŝ))², one batch per earlier task (:class:`HeldOldHeads`, ``ss-rl-jitter``'s
    weight). Where ``ss-rl-jitter`` spreads Gaussian noise around B_j, these states are DGR's, drawn from a model of the
    whole of D_j; where DGR weighs them at r = 0.85 beside a new-task loss without replay, this keeps Eq. (13) and its
    replay of B_j whole.
    """

    name = "ss-rl-vaehold"

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.vaes: dict[int, StateVAE] = {}
        """Per finished task j: the VAE of D_j's normalised states (head j's normaliser)."""

    def train_models(self, ctx: TaskContext) -> dict[str, float]:
        stats = super().train_models(ctx)
        b = self.cfg.baselines
        vae = StateVAE(ctx.obs.shape[1], b.generator_hidden).to(self.device)  # initialised on the CPU, then moved
        loss = fit(vae, ctx.obs, b.generator_updates, ctx.generator)
        self.vaes[ctx.task] = vae
        return {**stats, "vaehold_generator_loss": loss}

    def held(self) -> dict[int, StateVAE]:
        return self.vaes

    def draw(self, task: int, kept: StateVAE, states: torch.Tensor, ctx: TaskContext) -> tuple[torch.Tensor, torch.Tensor]:
        assert ctx.previous is not None
        return label_pool(kept.sample(self.cfg.baselines.generated_pool, ctx.generator), ctx.previous, task)

    def state(self) -> dict[str, Any]:
        return {**super().state(), "vaehold": {str(j): vae_state(v) for j, v in self.vaes.items()}}

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        hidden = self.cfg.baselines.generator_hidden
        self.vaes = {int(j): vae_from_state(saved, hidden, self.device) for j, saved in state.get("vaehold", {}).items()}


class SSRLPathHold(HeldOldHeads):
    """Variant (not the paper's): SS-RL, and each old head held to π before the task on its own model paths from B_j.

    Phase 2 also fits CRIL's one-step model s' = s + f(s, a) on D_i (as ``ss-rl-ownpath``: same width and updates,
    ``generator_hidden`` and ``generator_updates``), kept per task. Phase 3 selects B_i as SS-RL does (stitching,
    Eqs. 7-11), whole. When task k starts, each earlier task j draws ⌈``generated_pool``/h⌉ states of B_j uniformly
    (h = ``cril_rollout``), and from each head j of π as it was before task k acts h steps through task j's model; the
    ``generated_pool`` states reached are labelled by that head (π_prev_j), and phase 1 holds head j to them as
    ``ss-rl-jitter`` holds it on its jittered states (:class:`HeldOldHeads`). Where ``ss-rl-jitter`` spreads the
    states around B_j at random, these lie where head j's own actions lead from B_j, and are drawn again from the
    head as it is at each task's start (``ss-rl-ownpath`` stores its model states once, labelled by μ_i, in place of
    half of B_i's data states).
    """

    name = "ss-rl-pathhold"

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.dynamics: dict[int, Dynamics] = {}
        """Per finished task j: its one-step model (normalised states of head j)."""

    def train_models(self, ctx: TaskContext) -> dict[str, float]:
        stats = super().train_models(ctx)
        b = self.cfg.baselines
        self.dynamics[ctx.task], loss = fit_dynamics(ctx, b.generator_hidden, b.generator_updates, self.device)
        return {**stats, "pathhold_dynamics_loss": loss}

    def held(self) -> dict[int, Dynamics]:
        return self.dynamics

    def draw(self, task: int, kept: Dynamics, states: torch.Tensor, ctx: TaskContext) -> tuple[torch.Tensor, torch.Tensor]:
        n, h = self.cfg.baselines.generated_pool, self.cfg.baselines.cril_rollout
        previous = ctx.previous
        assert previous is not None
        i = torch.randint(len(states), (-(-n // h),), generator=ctx.generator, device=states.device)
        reached, acts = model_rollout(kept, lambda s: previous(s, task), states[i], h)
        return reached.reshape(-1, states.shape[1])[:n], acts.reshape(-1, acts.shape[-1])[:n]

    def state(self) -> dict[str, Any]:
        return {**super().state(), "pathhold": {str(j): dynamics_state(m) for j, m in self.dynamics.items()}}

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        hidden = self.cfg.baselines.generator_hidden
        self.dynamics = {int(j): dynamics_from_state(d, hidden, self.device) for j, d in state.get("pathhold", {}).items()}


def sim_pool_seed(phase_seed: int, task: int) -> int:
    """Reset seed of the first episode of ``ss-rl-simhold``'s pool for earlier task ``task`` in the phase seeded
    ``phase_seed`` (``ctx.seed``): offset by 10,000,000, far from every evaluation seed (``seed * 1000 + k``)."""
    return 10_000_000 + phase_seed * 1_000 + 100 * task


class SSRLSimHold(HeldOldHeads):
    """Diagnostic (not the paper's, and not offline): SS-RL, and each old head held to π before the task on the states
    it visits itself in the simulator.

    Everything is ``ss-rl-jitter``'s (:class:`HeldOldHeads`: Eq. (13) unchanged plus λ_r · mean_j (π_j(s) −
    π_prev_j(s))², one batch per earlier task, labelled by π before the task) but the states held: when task k starts,
    head j of π as it was before task k acts in MuJoCo on task j, from resets no evaluation uses, until it has visited
    ``generated_pool`` states, and those states are its pool. They are where head j's own actions take it, with no
    model error: ``ss-rl-pathhold`` reaches such states through a model learned from D_j and was measured about 4
    normalised units off head 0's own path on cheetah-vel M. This row reads the simulator during learning, so it is no
    continual *offline* method and no candidate for the tables' goal; it measures whether holding an old head on its
    own path keeps its return at all at SS-RL's weight (README, *The old heads held on their own simulator paths*).
    Phase 3 selects B_i as SS-RL does (stitching, Eqs. 7-11).
    """

    name = "ss-rl-simhold"

    def __init__(self, cfg: Any):
        super().__init__(cfg)
        self.learned: list[int] = []
        """The finished tasks (B_j itself is the loop's, ``ctx.buffers``; the task specs are ``ctx.tasks``)."""

    def build_memory(self, policy: MultiHeadPolicy, ctx: TaskContext) -> tuple[list[Trajectory], list[int], dict[str, float]]:
        out = super().build_memory(policy, ctx)
        if ctx.task not in self.learned:
            self.learned.append(ctx.task)
        return out

    def held(self) -> dict[int, int]:
        return {j: j for j in self.learned}

    def draw(self, task: int, kept: int, states: torch.Tensor, ctx: TaskContext) -> tuple[torch.Tensor, torch.Tensor]:
        previous = ctx.previous
        assert previous is not None and ctx.tasks, "phase 1 passes π before the task and the sequence's tasks"
        raw = visited_states(previous.numpy_head(task), ctx.tasks[task], self.cfg.baselines.generated_pool,
                             sim_pool_seed(ctx.seed, task), ctx.max_episode_steps)
        return label_pool(tensor(previous.normalizers[task](raw), states.device), previous, task)

    def state(self) -> dict[str, Any]:
        return {**super().state(), "simhold": {"learned": list(self.learned)}}

    def load_state(self, state: dict[str, Any]) -> None:
        super().load_state(state)
        self.learned = [int(j) for j in state.get("simhold", {}).get("learned", [])]


class SSRLSimHoldMix(SSRLSimHold):
    """Diagnostic (not the paper's, and not offline): ``ss-rl-simhold``, its hold weighted as DGR weighs its replay.

    Everything is ``ss-rl-simhold``'s (the pools of states each old head visits itself in MuJoCo, labelled by π before
    the task) but the weight: (1 − r) · Eq. (13) + r · mean_j (π_j(s) − π_prev_j(s))², r = ``dgr_ratio`` (0.85), as
    ``ss-rl-jitter-mix`` weighs ``ss-rl-jitter``'s hold: relative to Eq. (13) the hold weighs r / (1 − r) ≈ 5.7 times
    as much. It asks whether a hold on the right states keeps an old head's return once it is held hard enough
    (README, *The old heads held on their own simulator paths*).
    """

    name = "ss-rl-simhold-mix"

    def mix(self, new_loss: torch.Tensor, held: torch.Tensor, pools: int) -> torch.Tensor:
        return ratio_mix(new_loss, held, pools, self.cfg.baselines.dgr_ratio)


class SSRLJitterNoMBTS(SSRLJitter):
    """Variant (not the paper's): ``ss-rl-jitter`` on B_i selected by PCA from D_i alone (no stitching, as ``ss-rl-no-mbts``)."""

    name = "ss-rl-jitter-no-mbts"
    stitches = False


class SSRLNoPCA(Rehearsal):
    """Ablation: stitched data, top-n by return only."""

    name = "ss-rl-no-pca"
    stitches = True

    def choose(self, pool: list[Trajectory], ctx: TaskContext) -> list[int]:
        return top_return(pool, self.cfg.buffer_size)


class SSRLNoMBTS(SSRL):
    """Ablation: PCA selection on the original data."""

    name = "ss-rl-no-mbts"
    stitches = False


class VanillaER(Rehearsal):
    """Ablation: random trajectories of the original data."""

    name = "vanilla-er"

    def choose(self, pool: list[Trajectory], ctx: TaskContext) -> list[int]:
        return random_select(pool, self.cfg.buffer_size, ctx.seed)
