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
(README, *Table II on cheetah-vel M*).
"""

from __future__ import annotations

from typing import Any

from ssrl_core.baselines.base import ContinualMethod, TaskContext
from ssrl_core.baselines.ewc import AnchoredTrunk
from ssrl_core.policy import MultiHeadPolicy
from ssrl_core.selection import Trajectory, coverage_select, pca_select, random_select, top_return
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
