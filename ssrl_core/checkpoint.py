"""Checkpoint files: one ``torch.save`` file per checkpoint, written atomically.

A checkpoint holds the multi-head weights, the per-head normalisation statistics, the
task sequence, the config, the replay buffers and the progress; ``latest.pt`` beside
them is a copy of the newest. They load with ``weights_only=True`` (no pickled code).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import torch

FORMAT = "ssrl-checkpoint/1"


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` to ``path`` and refresh ``latest.pt`` in the same folder, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    torch.save({"format": FORMAT, **payload}, tmp)
    os.replace(tmp, path)
    latest_tmp = path.with_name("latest.pt.part")
    shutil.copyfile(path, latest_tmp)
    os.replace(latest_tmp, path.with_name("latest.pt"))
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint; ValueError naming the file when it is not one."""
    path = Path(path)
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a damaged file
        raise ValueError(f"{path} is not a readable checkpoint: {type(exc).__name__}: {exc}") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise ValueError(f"{path} is not an ssrl checkpoint (format {ck.get('format') if isinstance(ck, dict) else None!r})")
    return ck
