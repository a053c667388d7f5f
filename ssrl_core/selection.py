"""Trajectories and the replay-buffer selection of SS-RL (paper Sec. IV-B, Eqs. 7-11).

A dataset is cut into trajectories of at most ``segment_length`` steps along its
episodes (a full episode when ``segment_length`` ≥ the horizon). Each trajectory is
represented by its concatenated (s, a) sequence (Eqs. 7-8), resampled to a common
number of steps by linear interpolation over normalised time, so trajectories of
different length are comparable; features are standardised, reduced by PCA
(Eq. 9, scikit-learn) and compared by Euclidean distance (Eqs. 10-11). The buffer is
built greedily from the top-2m candidates by return: start with the best one, then
repeatedly add the candidate farthest (max-min distance) from those already chosen.

:func:`coverage_select` is the rule of the separately named variant ``ss-rl-coverage``
(not the paper's): the same PCA features, clustered by k-means into n clusters over the
whole pool, and the highest-return trajectory of each cluster.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from sklearn.cluster import KMeans
from sklearn.decomposition import PCA

from ssrl_core.data import TransitionArrays


@dataclass
class Trajectory:
    """A run of consecutive transitions."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    terminals: np.ndarray
    stitched: bool = False

    def __len__(self) -> int:
        return int(self.rewards.shape[0])

    @property
    def ret(self) -> float:
        """Undiscounted return."""
        return float(self.rewards.sum())


def split_trajectories(data: TransitionArrays, segment_length: int) -> list[Trajectory]:
    """Cut a dataset into trajectories along episode boundaries, ``segment_length`` steps at most."""
    if segment_length < 1:
        raise ValueError(f"segment_length must be >= 1, got {segment_length}")
    ends = np.flatnonzero((np.diff(data.episode) != 0) | data.terminated[:-1] | data.truncated[:-1]) + 1
    bounds = np.concatenate([[0], ends, [len(data)]])
    out = []
    for start, stop in zip(bounds[:-1], bounds[1:]):
        for s in range(int(start), int(stop), segment_length):
            e = min(s + segment_length, int(stop))
            out.append(Trajectory(data.obs[s:e], data.actions[s:e], data.rewards[s:e], data.next_obs[s:e],
                                  data.terminated[s:e].astype(bool)))
    return out


def trajectory_features(trajs: list[Trajectory], steps: int) -> np.ndarray:
    """Eqs. (7)-(8): concat(s_t, a_t) over time, resampled to ``steps`` steps, flattened."""
    feats = []
    for tr in trajs:
        x = np.concatenate([tr.obs, tr.actions], axis=1)
        if len(tr) == 1:
            x = np.repeat(x, steps, axis=0)
        else:
            src = np.linspace(0.0, 1.0, len(tr))
            dst = np.linspace(0.0, 1.0, steps)
            x = np.stack([np.interp(dst, src, x[:, d]) for d in range(x.shape[1])], axis=1)
        feats.append(x.ravel())
    return np.asarray(feats)


def pca_projection(trajs: list[Trajectory], steps: int = 50, components: int = 16, seed: int = 0) -> np.ndarray:
    """Eq. (9): the standardised (s, a) features of each trajectory projected on the first k principal components."""
    feats = trajectory_features(trajs, steps)
    feats = (feats - feats.mean(0)) / np.maximum(feats.std(0), 1e-8)
    k = max(1, min(components, len(trajs) - 1, feats.shape[1]))
    return PCA(n_components=k, random_state=seed).fit_transform(feats) if len(trajs) > 1 else feats[:, :1] * 0


def similarity_matrix(trajs: list[Trajectory], steps: int = 50, components: int = 16, seed: int = 0) -> np.ndarray:
    """Eqs. (9)-(11): Euclidean distances between PCA projections (smaller = more similar)."""
    proj = pca_projection(trajs, steps, components, seed)
    sq = (proj**2).sum(1)
    return np.sqrt(np.maximum(sq[:, None] + sq[None, :] - 2 * proj @ proj.T, 0.0))


def top_return(trajs: list[Trajectory], n: int) -> list[int]:
    """Indices of the ``n`` highest-return trajectories, best first."""
    return [int(i) for i in np.argsort([-t.ret for t in trajs], kind="stable")[:n]]


def pca_select(trajs: list[Trajectory], n: int, candidates: int, steps: int = 50, components: int = 16,
               seed: int = 0) -> list[int]:
    """SS-RL's buffer: ``n`` mutually dissimilar trajectories among the top ``candidates`` by return."""
    if n < 1:
        raise ValueError(f"buffer size must be >= 1, got {n}")
    pool = top_return(trajs, max(candidates, n))
    if len(pool) <= n:
        return pool
    dist = similarity_matrix([trajs[i] for i in pool], steps, components, seed)
    chosen = [0]
    nearest = dist[0].copy()
    while len(chosen) < n:
        nearest[chosen] = -1.0
        nxt = int(np.argmax(nearest))
        chosen.append(nxt)
        nearest = np.minimum(nearest, dist[nxt])
    return [pool[i] for i in chosen]


def coverage_select(trajs: list[Trajectory], n: int, steps: int = 50, components: int = 16, seed: int = 0) -> list[int]:
    """The ``ss-rl-coverage`` buffer: k-means (k = ``n``) of the PCA projections of every trajectory, then the
    highest-return member of each cluster, so that B_i covers the task's data as a whole (best return first)."""
    if n < 1:
        raise ValueError(f"buffer size must be >= 1, got {n}")
    if len(trajs) <= n:
        return top_return(trajs, len(trajs))
    proj = pca_projection(trajs, steps, components, seed)
    labels = KMeans(n_clusters=n, n_init=4, random_state=seed).fit(proj).labels_
    best = [max(np.flatnonzero(labels == c), key=lambda i: trajs[i].ret) for c in range(n)]
    return [int(i) for i in sorted(best, key=lambda i: -trajs[i].ret)]


def random_select(trajs: list[Trajectory], n: int, seed: int = 0) -> list[int]:
    """Vanilla ER's buffer: ``n`` trajectories drawn uniformly without replacement."""
    rng = np.random.default_rng(seed)
    return [int(i) for i in rng.choice(len(trajs), size=min(n, len(trajs)), replace=False)]


def nearest_distance(data: np.ndarray, buffer: np.ndarray, chunk: int = 4096) -> float:
    """Mean Euclidean distance from each row of ``data`` to its nearest row of ``buffer``.

    How well a buffer covers its task's data (normalised states): the replay diagnostics' ``coverage``,
    and the noise scale of ``ss-rl-jitter``."""
    b = torch.from_numpy(buffer.astype(np.float32))
    out = []
    for i in range(0, len(data), chunk):
        d = torch.from_numpy(data[i:i + chunk].astype(np.float32))
        out.append(torch.cdist(d, b).min(dim=1).values)
    return float(torch.cat(out).mean())
