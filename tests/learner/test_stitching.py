"""Trajectory stitching on a constructed dataset where a low-reward path crosses a rewarding one."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ssrl_core.config import DynamicsConfig, MBTSConfig
from ssrl_core.dynamics import credible

from ssrl_core.selection import Trajectory
from ssrl_core.stitching import MBTSModels, stitch, train_mbts


def _traj(rng, points, rewards) -> Trajectory:
    pts = np.asarray(points, float) + rng.normal(0, 0.05, (len(points), 2))
    obs, nxt = pts[:-1], pts[1:]
    return Trajectory(obs, np.clip(nxt - obs, -1, 1), np.asarray(rewards, float), nxt, np.zeros(len(obs), bool))


@pytest.fixture(scope="module")
def crossing():
    """Path A runs along y = 0 with reward 0; path B runs up x = 10 with reward 1 once y ≥ 0."""
    rng = np.random.default_rng(0)
    a = [_traj(rng, [(x, 0) for x in range(21)], [0.0] * 20) for _ in range(2)]
    b = [_traj(rng, [(10, y) for y in range(-10, 11)], [1.0 if y >= 0 else 0.0 for y in range(-10, 10)]) for _ in range(6)]
    cfg = MBTSConfig(dynamics=DynamicsConfig(max_updates=1500, hidden=(64, 64)), value_updates=1500, value_hidden=(64, 64),
                     cvae_updates=1500, cvae_hidden=64, gan_updates=600, gan_hidden=64, iterations=3)
    trajs = a + b
    models = train_mbts(trajs, cfg, seed=0, progress=None)
    return trajs, models, cfg


def test_stitched_dataset_takes_the_better_continuation(crossing):
    trajs, models, cfg = crossing
    result = stitch(trajs, models, cfg)
    assert result.events > 0 and result.replaced > 0
    assert result.return_after > result.return_before
    improved_a = [t for t in result.trajectories[:2] if t.stitched]
    assert improved_a, "path A must be stitched onto path B"
    for t in improved_a:
        assert len(t) == 20
        assert np.max(t.obs[:, 1]) > 5.0, "the stitched A follows B's rewarding continuation up the y axis"
        assert t.ret > 0.0
    for t, orig in zip(result.trajectories, trajs):
        assert t.ret >= orig.ret, "a trajectory is only replaced by a better one"


def test_no_event_breaks_principles(crossing):
    trajs, models, cfg = crossing
    result = stitch(trajs, models, cfg)
    assert result.checks
    s = torch.as_tensor(np.array([c[0] for c in result.checks]), dtype=torch.float32)
    cand = torch.as_tensor(np.array([c[1] for c in result.checks]), dtype=torch.float32)
    orig = torch.as_tensor(np.array([c[2] for c in result.checks]), dtype=torch.float32)
    assert credible(models.dynamics, s, cand, orig).all(), "Principle 1 (Eq. 2)"
    v_cand = models.v(models.norm(cand.numpy().astype(np.float64)))
    v_orig = models.v(models.norm(orig.numpy().astype(np.float64)))
    assert (v_cand > v_orig).all(), "Principle 2: V(ŝ') > V(s')"


def test_models_round_trip(crossing):
    trajs, models, cfg = crossing
    again = MBTSModels.from_state(models.state(), cfg)
    x = torch.randn(5, 2)
    assert torch.equal(again.v(x), models.v(x))
    assert torch.equal(again.dynamics.log_likelihood(x, x + 1), models.dynamics.log_likelihood(x, x + 1))
    assert torch.equal(again.cvae.action(x, x), models.cvae.action(x, x))
