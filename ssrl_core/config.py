"""Settings of every stage, as frozen dataclasses with a docstring per field.

Kept apart from the code that uses them (and free of torch, Gymnasium and MuJoCo), so
that ``ssrl --help`` and the tools that only read or write configs start at once. Each
module imports its own config from here: TD3+BC (:mod:`ssrl_core.td3bc`), the forward
ensemble (:mod:`ssrl_core.dynamics`), stitching (:mod:`ssrl_core.stitching`), the
baselines (:mod:`ssrl_core.baselines`), the continual learner (:mod:`ssrl_core.continual`)
and the collector (:mod:`ssrl_core.collect`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ssrl_core.tasks import check_family

METHODS = ("ss-rl", "finetune", "multitask", "ewc", "packnet", "dgr", "t-dgr", "cril", "vanilla-er", "ss-rl-no-pca",
           "ss-rl-no-mbts", "ss-rl-coverage", "ss-rl-anchored", "ss-rl-ownpath", "ss-rl-jitter",
           "ss-rl-jitter-no-mbts", "ss-rl-pathhold", "ss-rl-jitter-mix", "ss-rl-vaehold", "ss-rl-simhold", "ss-rl-simhold-mix")
"""Learners of this loop: SS-RL, the baselines of the paper, the ablations, eight variants and two diagnostics that read
the simulator while they learn (``ssrl_core.baselines``)."""
DEVICE_CHOICES = "auto (a CUDA GPU when there is one), cpu, cuda or cuda:N"
"""Where a run computes (:func:`ssrl_core.device.resolve_device`); not a config field: it is where a run happens."""
BENCH_TEACHER_STEPS = {"cheetah-vel": 30_000, "walker-dir": 30_000, "ant-dir": 60_000}
"""Teacher updates per task at bench scale, per family (README, *Bench protocol*: what the teachers reach; on
ant-dir no budget of 30k, 60k and 100k put every seed-0 teacher above standing still, and 60k had the most
tasks above it, 4 of 5, and the highest mean)."""
BENCH_STEPS = 10_000
"""π updates per task at bench scale."""
BENCH_SAC_STEPS = {"cheetah-vel": 80_000, "walker-dir": 80_000, "ant-dir": 100_000}
"""Online steps per task at bench scale (40k steps left cheetah-vel's fast targets near standing
still; SAC's 120k and 300k left ant-dir-0's best evaluation, 928 and 954, below standing still, 993,
where CrossQ passed it within 40k: ant-dir uses CrossQ, ``BENCH_ALGORITHM``; bags/README.md gives
what each budget reached). A run longer than a sitting is saved and resumed (``--checkpoint-every``)."""
ALGORITHMS = ("sac", "crossq")
"""Online learners the collector can slice M-R and M from (:class:`CollectConfig`'s ``algorithm``)."""
BENCH_ALGORITHM = {"cheetah-vel": "sac", "walker-dir": "sac", "ant-dir": "crossq"}
"""Online learner per family at bench scale (ant-dir: SAC stood still for 300k steps; CrossQ walked; README, *Datasets*)."""
BENCH_MEDIUM_BASE = {"cheetah-vel": "random", "walker-dir": "random", "ant-dir": "floor"}
"""Medium base per family at bench scale (ant-dir: standing still is the floor to beat)."""


@dataclass(frozen=True)
class TD3BCConfig:
    """TD3+BC hyperparameters."""

    hidden: tuple[int, ...] = (256, 256)
    """Hidden sizes of actor and critics."""
    actor_lr: float = 3e-4
    """Actor learning rate."""
    critic_lr: float = 3e-4
    """Critic learning rate."""
    gamma: float = 0.99
    """Discount."""
    tau: float = 0.005
    """Target smoothing coefficient."""
    policy_noise: float = 0.2
    """Std of target policy noise."""
    noise_clip: float = 0.5
    """Clip of target policy noise."""
    policy_freq: int = 2
    """Actor (and target) update every this many critic updates."""
    alpha: float = 2.5
    """Weight α of the Q term: λ = α / mean|Q|."""


@dataclass(frozen=True)
class DynamicsConfig:
    """Ensemble settings (the MBTS code: 7 members, 4×200, 5 elites, lr 3e-4, batch 256)."""

    members: int = 7
    """Ensemble members trained."""
    elites: int = 5
    """Members kept (lowest held-out loss)."""
    hidden: tuple[int, ...] = (200, 200, 200, 200)
    """Hidden sizes."""
    lr: float = 3e-4
    """Adam learning rate."""
    batch_size: int = 256
    """Batch per member."""
    max_updates: int = 20_000
    """Update budget."""
    eval_every: int = 250
    """Updates between held-out evaluations."""
    patience: int = 5
    """Evaluations without improvement before stopping."""
    holdout: float = 0.1
    """Held-out fraction."""


@dataclass(frozen=True)
class MBTSConfig:
    """Budgets and sizes of the stitching models and of the stitching itself."""

    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    """Forward ensemble settings."""
    value_updates: int = 20_000
    """TD(0) updates of V."""
    value_hidden: tuple[int, ...] = (256, 256)
    """Hidden sizes of V."""
    cvae_updates: int = 20_000
    """Updates of the inverse-dynamics CVAE (lr 1e-4, batch 100)."""
    cvae_hidden: int = 750
    """Hidden width of the CVAE (the MBTS code: 750; 128 for small data)."""
    gan_updates: int = 10_000
    """Generator updates of the reward WGAN (5 critic updates each)."""
    gan_hidden: int = 512
    """Hidden width of generator and critic."""
    neighbours: int = 10
    """Candidate next states per transition (exact nearest neighbours, normalised states)."""
    iterations: int = 10
    """Stitching passes over the dataset."""
    improvement: float = 0.1
    """Relative return gain a stitched trajectory needs to replace its original."""
    gamma: float = 0.99
    """Discount of V."""


@dataclass(frozen=True)
class BaselineConfig:
    """Settings of the baselines (the defaults of their public code where it has them)."""

    ewc_lambda: float = 1e4
    """EWC penalty coefficient (Continual World uses about 1e4)."""
    ewc_samples: int = 256
    """States of the task whose squared per-sample gradients estimate the Fisher information."""
    packnet_retrain_fraction: float = 0.1
    """PackNet: retraining updates after pruning, as a fraction of the phase-1 updates."""
    generator_updates: int = 2000
    """Updates of each generative-replay model (VAE, diffusion, dynamics)."""
    generator_hidden: int = 256
    """Hidden width of the generative models."""
    generated_pool: int = 4096
    """Generated states per earlier task, drawn once when a task starts."""
    dgr_ratio: float = 0.85
    """DGR: weight r of the generated replay in (1 - r)·L_new + r·L_replay."""
    tdgr_ratio: float = 0.9
    """t-DGR: the same weight."""
    cril_ratio: float = 0.85
    """CRIL: the same weight."""
    tdgr_horizon: int = 16
    """t-DGR: steps per generated trajectory segment."""
    diffusion_steps: int = 50
    """t-DGR: denoising steps."""
    cril_rollout: int = 10
    """CRIL: steps of each model rollout from a generated start state."""


@dataclass(frozen=True)
class LearnConfig:
    """Settings of one continual offline run (saved beside every checkpoint and result)."""

    method: str = "ss-rl"
    """ss-rl, finetune, multitask (all tasks at once), ewc, packnet, dgr, t-dgr, cril, vanilla-er, ss-rl-no-pca, ss-rl-no-mbts,
    ss-rl-coverage (a variant, not the paper's: buffers by PCA k-means coverage), ss-rl-anchored (a variant, not the
    paper's: SS-RL plus EWC's penalty on the trunk), ss-rl-ownpath (a variant, not the paper's: half of B_i's states
    are the head's own model rollouts), ss-rl-jitter (a variant, not the paper's: SS-RL plus old heads held to π before
    the task on states jittered around B_j), ss-rl-jitter-no-mbts (a variant, not the paper's: ss-rl-jitter with B_i
    selected from D_i without stitching), ss-rl-pathhold (a variant, not the paper's: SS-RL plus old heads held to π
    before the task on the states their own actions reach from B_j through a learned model), ss-rl-jitter-mix (a variant, not
    the paper's: ss-rl-jitter with its hold weighted as DGR weighs its generated replay), ss-rl-vaehold (a variant, not the
    paper's: SS-RL plus old heads held to π before the task on states drawn from a VAE of D_j, DGR's generator),
    ss-rl-simhold (a diagnostic, not offline: SS-RL plus old heads held to π before the task on the states each visits
    itself in the simulator), ss-rl-simhold-mix (a diagnostic, not offline: ss-rl-simhold with its hold weighted as DGR
    weighs its generated replay)."""
    seed: int = 0
    """Seed of every phase (phase seeds derive from it, the task and the phase)."""
    steps: int = 150_000
    """Phase-1 updates of π per task (Eq. 13); with ``schedule="joint"`` also the teacher's."""
    teacher_steps: int = 150_000
    """TD3+BC updates of each teacher μ_i (``schedule="sequential"``)."""
    schedule: str = "sequential"
    """sequential: μ_i trained first (cached, shared by all methods), then π distilled; joint: Algorithm 1's single loop."""
    replay_target: str = "teacher"
    """What head j copies on B_j's states in Eq. (13): teacher = μ_j(s) (OER's DBC code), data = the stored action."""
    batch_size: int = 256
    """Batch of D_i per update (and of each replayed buffer)."""
    lambda_r: float = 1.0
    """Weight λ_r of the replay term of Eq. (13)."""
    buffer_size: int = 150
    """Trajectories kept per task in B_i (paper: 50-300)."""
    candidates: int = 600
    """Top-2m trajectories by return among which PCA picks the buffer."""
    segment_length: int = 1000
    """Steps per trajectory when datasets are cut along episodes."""
    pca_steps: int = 50
    """Steps every trajectory is resampled to before PCA."""
    pca_components: int = 16
    """PCA components k of Eq. (9)."""
    eval_episodes: int = 5
    """Evaluation episodes per task and evaluation."""
    eval_interval: int = 10_000
    """Phase-1 updates between learning-curve evaluations."""
    max_episode_steps: int = 1000
    """Evaluation horizon."""
    policy_hidden: tuple[int, ...] = (256, 256)
    """Trunk of π (the last size feeds the heads)."""
    teacher: TD3BCConfig = field(default_factory=TD3BCConfig)
    """TD3+BC settings of the teachers μ_i."""
    mbts: MBTSConfig = field(default_factory=MBTSConfig)
    """Stitching models and stitching."""
    baselines: BaselineConfig = field(default_factory=BaselineConfig)
    """Settings of EWC, PackNet and the generative-replay baselines."""
    policy_lr: float = 3e-4
    """Adam learning rate of π."""
    threads: int = 1
    """torch threads of this process."""

    def validate(self) -> "LearnConfig":
        """Raise ValueError for settings that cannot work."""
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}; expected one of {', '.join(METHODS)}")
        for name in ("steps", "teacher_steps", "batch_size", "buffer_size", "candidates", "segment_length", "eval_episodes",
                     "eval_interval", "max_episode_steps", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"{f.name} must be a finite number, got {value}")
        if self.lambda_r < 0:
            raise ValueError(f"lambda_r must be >= 0, got {self.lambda_r}")
        if self.schedule not in ("sequential", "joint"):
            raise ValueError(f"schedule must be sequential or joint, got {self.schedule!r}")
        if self.replay_target not in ("teacher", "data"):
            raise ValueError(f"replay_target must be teacher or data, got {self.replay_target!r}")
        return self

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "LearnConfig":
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["teacher"] = TD3BCConfig(**{**d["teacher"], "hidden": tuple(d["teacher"]["hidden"])})
        m = dict(d["mbts"])
        m["dynamics"] = DynamicsConfig(**{**m["dynamics"], "hidden": tuple(m["dynamics"]["hidden"])})
        m["value_hidden"] = tuple(m["value_hidden"])
        d["mbts"] = MBTSConfig(**m)
        d["baselines"] = BaselineConfig(**d.get("baselines", {}))
        d["policy_hidden"] = tuple(d["policy_hidden"])
        return LearnConfig(**d)

    @staticmethod
    def for_scale(scale: str, family: str = "cheetah-vel", **overrides: Any) -> "LearnConfig":
        """``smoke`` (seconds; tests), ``bench`` (one family within about an hour here), ``paper``.

        ``family`` is that of the data (:func:`ssrl_core.bag.folder_family`): the bench teacher
        budget is set per family (``BENCH_TEACHER_STEPS``)."""
        if scale == "smoke":
            base = LearnConfig(
                steps=120, teacher_steps=120, batch_size=64, buffer_size=4, candidates=8, segment_length=25, pca_steps=10,
                eval_episodes=1, eval_interval=60, max_episode_steps=50, policy_hidden=(64, 64),
                teacher=TD3BCConfig(hidden=(64, 64)),
                mbts=MBTSConfig(dynamics=DynamicsConfig(members=3, elites=2, hidden=(32, 32), max_updates=60, eval_every=30),
                                value_updates=60, value_hidden=(32, 32), cvae_updates=60, cvae_hidden=32,
                                gan_updates=10, gan_hidden=32, iterations=1),
                baselines=BaselineConfig(ewc_samples=16, generator_updates=40, generator_hidden=32, generated_pool=256,
                                         tdgr_horizon=8, diffusion_steps=10, cril_rollout=5))
        elif scale == "bench":
            base = LearnConfig(
                steps=BENCH_STEPS, teacher_steps=BENCH_TEACHER_STEPS[check_family(family)], buffer_size=20, candidates=80,
                segment_length=100, pca_steps=50, eval_episodes=5, eval_interval=2000,
                mbts=MBTSConfig(dynamics=DynamicsConfig(max_updates=2000), value_updates=2000, cvae_updates=2000,
                                cvae_hidden=128, gan_updates=400, gan_hidden=128, iterations=2),
                baselines=BaselineConfig(generator_updates=2000, generator_hidden=256, generated_pool=4096))
        elif scale == "paper":
            base = LearnConfig()
        else:
            raise ValueError(f"unknown scale {scale!r}; expected smoke, bench or paper")
        return dataclasses.replace(base, **overrides)


@dataclass(frozen=True)
class CollectConfig:
    """Settings of one collection run (saved in every file's metadata)."""

    family: str = "cheetah-vel"
    """Task family: ant-dir, cheetah-vel or walker-dir."""
    seed: int = 0
    """Seed of the task sequence, SAC and the environments."""
    n_tasks: int = 5
    """Length of the task sequence."""
    algorithm: str = "sac"
    """The online learner whose run the data are sliced from: ``sac`` (SBX SAC, 256×256) or ``crossq`` (SBX CrossQ,
    SAC without target networks and with batch normalisation, 256×256 critics; README, *Datasets*: ant-dir)."""
    sac_steps: int = 40_000
    """Environment steps of the online run per task (SAC or CrossQ); the reference is the best evaluation within them."""
    learning_starts: int = 1_000
    """Uniform-random warm-up steps before SAC learns (at most 10 % of ``mr_floor``)."""
    eval_interval: int = 5_000
    """Environment steps between evaluations of the deterministic policy."""
    eval_episodes: int = 5
    """Episodes per evaluation, and for the uniform-random and zero-action returns."""
    mr_floor: int = 30_000
    """M-R holds at least this many transitions (more when medium comes later)."""
    m_transitions: int = 10_000
    """Transitions of the M dataset, rolled out with the medium policy."""
    max_episode_steps: int = 1_000
    """Episode horizon."""
    medium_fraction: float = 1.0 / 3.0
    """Fraction of the way from the medium base to the reference that defines medium."""
    medium_base: str = "random"
    """What medium counts from: random = R_random (D4RL's convention); floor = max(R_random, R_zero), the better
    do-nothing floor (ant-dir: standing still earns the survival bonus, 993 against 3 for uniform-random actions)."""
    float32: bool = True
    """Store transitions as ``std_msgs/Float32MultiArray`` (half the size of float64)."""

    @staticmethod
    def for_scale(scale: str, family: str = "cheetah-vel", **overrides: Any) -> "CollectConfig":
        """Config of a named scale: ``smoke`` (seconds), ``bench`` (minutes per task), ``paper``."""
        presets = {
            "smoke": dict(sac_steps=600, learning_starts=40, eval_interval=200, eval_episodes=1, mr_floor=400,
                          m_transitions=200, max_episode_steps=100),
            "bench": dict(sac_steps=BENCH_SAC_STEPS[check_family(family)], medium_base=BENCH_MEDIUM_BASE[family],
                          algorithm=BENCH_ALGORITHM[family]),
            "paper": dict(sac_steps=1_000_000, learning_starts=10_000, eval_interval=10_000, mr_floor=200_000,
                          m_transitions=100_000),
        }
        if scale not in presets:
            raise ValueError(f"unknown scale {scale!r}; expected one of {', '.join(presets)}")
        return dataclasses.replace(CollectConfig(family=family), **{**presets[scale], **overrides})

    def validate(self) -> "CollectConfig":
        """Raise ValueError for settings that cannot work."""
        check_family(self.family)
        for name in ("n_tasks", "sac_steps", "eval_interval", "eval_episodes", "mr_floor", "m_transitions",
                     "max_episode_steps", "learning_starts"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.mr_floor > self.sac_steps:
            raise ValueError(f"mr_floor {self.mr_floor} exceeds the SAC budget sac_steps {self.sac_steps}")
        if self.learning_starts > 0.1 * self.mr_floor:
            raise ValueError(f"learning_starts {self.learning_starts} is more than 10 % of mr_floor {self.mr_floor}")
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}")
        if self.medium_base not in ("random", "floor"):
            raise ValueError(f"medium_base must be random or floor, got {self.medium_base!r}")
        if not 0.0 < self.medium_fraction <= 1.0:
            raise ValueError(f"medium_fraction must be in (0, 1], got {self.medium_fraction}")
        return self


def default_run_dir(bags: str | Path, method: str, scale: str, seed: int) -> str:
    """Where a run goes unless told: ``runs/<family>-<quality>-<method>-<scale>-seed<seed>`` (``ssrl learn``, learner_node)."""
    bags = Path(bags)
    return f"runs/{bags.parent.name}-{bags.name}-{method}-{scale}-seed{seed}"
