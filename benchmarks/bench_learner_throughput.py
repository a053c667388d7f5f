"""Learner throughput, side by side in one run (1 torch thread, CPU).

    benchmarks/setup_peer.sh        # once: .venv-bench with the d3rlpy peer
    .venv-bench/bin/python benchmarks/bench_learner_throughput.py

* TD3+BC updates/s: ssrl's TD3BC vs d3rlpy's TD3PlusBC on the same data (cheetah-vel
  task 0 M-R of the shipped bags), batch 256, 256×256 actor and critics, normalised states,
  including batch sampling on both sides.
* Ensemble dynamics updates/s: the batched 7-member ensemble vs a loop of 7 separate models.
* Stitching transitions/s on that dataset, and PCA selection time for 2m = 600 candidates.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ssrl_core.bag import read_transitions  # noqa: E402
from ssrl_core.config import DynamicsConfig, MBTSConfig  # noqa: E402
from ssrl_core.dynamics import GaussianEnsemble  # noqa: E402
from ssrl_core.machine import cpu_model  # noqa: E402
from ssrl_core.networks import Normalizer, mlp  # noqa: E402
from ssrl_core.selection import pca_select, split_trajectories  # noqa: E402
from ssrl_core.stitching import stitch, train_mbts  # noqa: E402
from ssrl_core.td3bc import TD3BC  # noqa: E402


def ours_td3bc(data, steps: int) -> float:
    norm = Normalizer.fit(data.obs)
    o, o2 = torch.from_numpy(norm(data.obs)), torch.from_numpy(norm(data.next_obs))
    a = torch.as_tensor(data.actions, dtype=torch.float32)
    r = torch.as_tensor(data.rewards, dtype=torch.float32)
    d = torch.as_tensor(data.terminated, dtype=torch.float32)
    agent = TD3BC(o.shape[1], a.shape[1])
    def step():
        i = torch.randint(len(o), (256,))
        agent.update(o[i], a[i], r[i], o2[i], d[i])
    for _ in range(20):
        step()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - t)


def d3rlpy_td3bc(data, steps: int) -> float:
    import d3rlpy

    dataset = d3rlpy.dataset.MDPDataset(data.obs.astype(np.float32), data.actions.astype(np.float32),
                                        data.rewards.astype(np.float32), data.terminated.astype(np.float32),
                                        timeouts=data.truncated.astype(np.float32))
    enc = d3rlpy.models.VectorEncoderFactory([256, 256])
    algo = d3rlpy.algos.TD3PlusBCConfig(batch_size=256, alpha=2.5, actor_encoder_factory=enc, critic_encoder_factory=enc,
                                        observation_scaler=d3rlpy.preprocessing.StandardObservationScaler()).create(device="cpu:0")
    algo.build_with_dataset(dataset)
    algo.observation_scaler.fit_with_transition_picker(dataset.episodes, dataset.transition_picker) if hasattr(
        algo.observation_scaler, "fit_with_transition_picker") else None
    for _ in range(20):
        algo.update(dataset.sample_transition_batch(256))
    t = time.perf_counter()
    for _ in range(steps):
        algo.update(dataset.sample_transition_batch(256))
    return steps / (time.perf_counter() - t)


def ensemble_rates(data, steps: int) -> tuple[float, float]:
    cfg = DynamicsConfig()
    o = torch.as_tensor(data.obs, dtype=torch.float32)
    o2 = torch.as_tensor(data.next_obs, dtype=torch.float32)
    model = GaussianEnsemble(o.shape[1], cfg, data.obs, data.next_obs)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, fused=True)
    t = time.perf_counter()
    for _ in range(steps):
        idx = torch.randint(len(o), (cfg.members, cfg.batch_size))
        mean, log_std = model.predict(o[idx])
        y = model._target(o[idx], o2[idx])
        loss = ((((mean - y) ** 2) * torch.exp(-2 * log_std) + 2 * log_std).sum(-1).mean(-1)).sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
    batched = steps / (time.perf_counter() - t)
    nets = [mlp(o.shape[1], 2 * o.shape[1], cfg.hidden) for _ in range(cfg.members)]
    opts = [torch.optim.Adam(n.parameters(), lr=cfg.lr, fused=True) for n in nets]
    t = time.perf_counter()
    for _ in range(steps):
        for net, op in zip(nets, opts):
            i = torch.randint(len(o), (cfg.batch_size,))
            mean, log_std = net(o[i]).chunk(2, -1)
            loss = (((mean - (o2[i] - o[i])) ** 2) * torch.exp(-2 * log_std) + 2 * log_std).sum(-1).mean()
            op.zero_grad()
            loss.backward()
            op.step()
    loop = steps / (time.perf_counter() - t)
    return batched, loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", default="bags/cheetah-vel/mr/task-0.mcap")
    parser.add_argument("--steps", type=int, default=500)
    args = parser.parse_args()
    torch.set_num_threads(1)
    data, _ = read_transitions(args.bag)
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores, torch {torch.__version__}, 1 thread; data {args.bag} ({len(data)} transitions)\n")
    rows = []
    ours = ours_td3bc(data, args.steps)
    peer = d3rlpy_td3bc(data, args.steps)
    rows.append(("TD3+BC updates/s, batch 256 (ssrl TD3BC vs d3rlpy 2.8.1 TD3PlusBC)", ours, peer))
    batched, loop = ensemble_rates(data, args.steps // 2)
    rows.append(("dynamics ensemble updates/s, 7 × (4×200), batch 256 (batched vs loop of 7 models)", batched, loop))
    print("| measure | ssrl | baseline | ratio |\n|---|---:|---:|---:|")
    for name, a, b in rows:
        print(f"| {name} | {a:,.1f} | {b:,.1f} | {a / b:.2f}× |")
    trajs = split_trajectories(data, 100)
    cfg = MBTSConfig(dynamics=DynamicsConfig(max_updates=300), value_updates=300, cvae_updates=300, cvae_hidden=128,
                     gan_updates=50, gan_hidden=128, iterations=1)
    models = train_mbts(trajs, cfg, seed=0)
    t = time.perf_counter()
    result = stitch(trajs, models, cfg)
    dt = time.perf_counter() - t
    print(f"\nstitching, one pass over {len(data)} transitions (10 neighbours, exact search): {len(data) / dt:,.0f} transitions/s "
          f"({dt:.1f} s, {result.events} events)")
    segs = split_trajectories(data, 33)[:600]
    t = time.perf_counter()
    chosen = pca_select(segs, n=150, candidates=600, steps=33)
    print(f"PCA selection of n = 150 among 2m = {len(segs)} candidate trajectories of 33 steps: {time.perf_counter() - t:.2f} s "
          f"({len(chosen)} chosen)")


if __name__ == "__main__":
    main()
