"""Continual-learning metrics (paper Eq. 14), tables and learning-curve plots as files."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def per_bwt(matrix: list[list[float | None]]) -> tuple[float, float | None]:
    """Eq. (14): PER = mean_n a[N][n]; BWT = mean_{n<N} (a[n][n] - a[N][n]) (lower = less forgetting).

    ``matrix[i][j]`` is the mean return on task j after training through task i
    (None where not evaluated). BWT is None for a single task or a missing diagonal.
    """
    n = len(matrix)
    last = matrix[-1]
    if any(v is None for v in last[:n]):
        raise ValueError("the last row of the matrix must hold every task's return")
    per = float(np.mean([last[j] for j in range(n)]))
    losses = head_losses(matrix)
    if n < 2 or any(v is None for v in losses):
        return per, None
    return per, float(np.mean(losses))


def head_losses(matrix: list[list[float | None]]) -> list[float | None]:
    """Eq. (14)'s BWT terms: each old head's return right after its own task minus its final one, a[n][n] − a[N][n]
    for n < N; None where either is not evaluated."""
    last = matrix[-1]
    return [None if matrix[n][n] is None or last[n] is None else matrix[n][n] - last[n] for n in range(len(matrix) - 1)]


def matrix_markdown(matrix: list[list[float | None]], names: list[str]) -> str:
    """a[i][j] as a Markdown table (rows: after task i; columns: task j)."""
    head = "| after \\ on | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names) + "\n"
    rows = []
    for i, row in enumerate(matrix):
        cells = ["" if v is None else f"{v:.1f}" for v in row]
        rows.append(f"| {names[i] if i < len(names) else i} | " + " | ".join(cells) + " |")
    return head + "\n".join(rows) + "\n"


def plot_curves(curves: dict[str, list[tuple[int, float]]], boundaries: list[int], path: str | Path, title: str) -> Path:
    """Fig. 2-style learning curves: return of every task vs training step, one line per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, points in curves.items():
        if points:
            xs, ys = zip(*points)
            ax.plot(xs, ys, marker=".", label=name)
    for b in boundaries:
        ax.axvline(b, color="grey", linewidth=0.6, linestyle="--")
    ax.set_xlabel("training step (all tasks)")
    ax.set_ylabel("episode return")
    ax.set_title(title)
    ax.legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_method_curves(curves: dict[str, list[dict[str, list[tuple[int, float]]]]], path: str | Path, title: str) -> Path:
    """Fig. 2: one panel per task, one line per method (mean over seeds of the learning curves)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({name for runs in curves.values() for run in runs for name in run})
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.2 * len(tasks), 3.2), squeeze=False, sharex=True)
    for ax, task in zip(axes[0], tasks):
        for method, runs in curves.items():
            series = [dict(run.get(task, [])) for run in runs]
            steps = sorted(set().union(*[s.keys() for s in series])) if series else []
            if steps:
                ax.plot(steps, [np.mean([s[x] for s in series if x in s]) for x in steps], marker=".", label=method)
        ax.set_title(task, fontsize="small")
        ax.set_xlabel("training step")
    axes[0][0].set_ylabel("episode return")
    axes[0][-1].legend(fontsize="x-small")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
