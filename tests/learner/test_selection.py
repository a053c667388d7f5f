"""PCA selection (Eqs. 7-11) covers every cluster of trajectories; top-return alone does not."""

from __future__ import annotations

import numpy as np

from ssrl_core.data import TransitionArrays
from ssrl_core.selection import (Trajectory, coverage_select, pca_select, similarity_matrix, split_trajectories,
                                 top_return)


def _clusters(rng, n_per=10, length=30):
    trajs, labels = [], []
    for c in range(4):
        centre = np.zeros(5)
        centre[c] = 4.0
        for _ in range(n_per):
            obs = centre + rng.normal(0, 0.3, (length, 5))
            # Cluster 0 has the highest returns, so top-return picks only from it.
            rewards = np.full(length, 10.0 - c) + rng.normal(0, 0.01, length)
            trajs.append(Trajectory(obs, rng.normal(0, 0.1, (length, 2)), rewards, obs, np.zeros(length, bool)))
            labels.append(c)
    return trajs, np.array(labels)


def test_pca_buffer_covers_all_clusters():
    trajs, labels = _clusters(np.random.default_rng(0))
    chosen = pca_select(trajs, n=4, candidates=40, steps=10)
    assert set(labels[chosen]) == {0, 1, 2, 3}
    assert chosen[0] == top_return(trajs, 1)[0], "the best trajectory comes first"
    assert set(labels[top_return(trajs, 4)]) == {0}


def test_coverage_buffer_takes_the_best_trajectory_of_every_cluster():
    """The ss-rl-coverage variant: one trajectory per k-means cluster, the best by return, best first."""
    trajs, labels = _clusters(np.random.default_rng(1))
    chosen = coverage_select(trajs, n=4, steps=10)
    assert sorted(labels[chosen]) == [0, 1, 2, 3]
    for c in chosen:
        same = np.flatnonzero(labels == labels[c])
        assert trajs[c].ret == max(trajs[i].ret for i in same), "the best of its cluster"
    assert chosen[0] == top_return(trajs, 1)[0] and coverage_select(trajs, n=4, steps=10) == chosen
    assert sorted(coverage_select(trajs[:3], n=4, steps=10)) == [0, 1, 2], "fewer trajectories than slots: all of them"


def test_similarity_is_symmetric_and_small_within_clusters():
    trajs, labels = _clusters(np.random.default_rng(1), n_per=3)
    d = similarity_matrix(trajs, steps=10)
    assert np.allclose(d, d.T) and np.allclose(np.diag(d), 0.0, atol=1e-6)
    same = d[labels[:, None] == labels[None, :]]
    other = d[labels[:, None] != labels[None, :]]
    assert same.max() < other.min()


def test_trajectories_of_different_length_are_comparable():
    rng = np.random.default_rng(2)
    short = Trajectory(np.zeros((7, 3)), np.zeros((7, 1)), np.ones(7), np.zeros((7, 3)), np.zeros(7, bool))
    long = Trajectory(np.zeros((40, 3)), np.zeros((40, 1)), np.ones(40), np.zeros((40, 3)), np.zeros(40, bool))
    far = Trajectory(np.ones((40, 3)) * 5, rng.normal(size=(40, 1)), np.ones(40), np.zeros((40, 3)), np.zeros(40, bool))
    d = similarity_matrix([short, long, far], steps=20)
    assert d[0, 1] < d[0, 2] and d[0, 1] < 1e-6


def test_split_along_episodes():
    n = 25
    arrays = TransitionArrays(np.arange(n)[:, None] * 1.0, np.zeros((n, 1)), np.ones(n), np.arange(n)[:, None] + 1.0,
                              np.zeros(n, bool), np.array([i in (9, 24) for i in range(n)]), np.zeros(n, int),
                              np.array([0] * 10 + [1] * 15), np.array(list(range(10)) + list(range(15))))
    parts = split_trajectories(arrays, segment_length=8)
    assert [len(p) for p in parts] == [8, 2, 8, 7]
