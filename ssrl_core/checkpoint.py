"""Checkpoint files: one ``torch.save`` file per checkpoint, written atomically.

A checkpoint holds the multi-head weights, the per-head normalisation statistics, the
task sequence, the config, the replay buffers and the progress; ``latest.pt`` beside
them is a copy of the newest. They load with ``weights_only=True`` (no pickled code).
Every file holds a SHA-256 digest of its content (tensors byte for byte, and every other
value), verified on every load, so a flipped bit is an error rather than a silently
different policy. Tensors are stored on the CPU whatever device computed them, so a
checkpoint written on a GPU loads, evaluates and serves anywhere.
"""

from __future__ import annotations

import hashlib
import io
import os
import shutil
from pathlib import Path
from typing import Any

import torch

FORMAT = "ssrl-checkpoint/1"


def digest(obj: Any) -> str:
    """SHA-256 of a checkpoint payload: dict keys in sorted order, tensors by dtype, shape and bytes."""
    h = hashlib.sha256()

    def walk(x: Any) -> None:
        if isinstance(x, dict):
            h.update(b"{")
            for k in sorted(x, key=str):
                h.update(repr(k).encode())
                walk(x[k])
            h.update(b"}")
        elif isinstance(x, (list, tuple)):
            h.update(b"[")
            for v in x:
                walk(v)
            h.update(b"]")
        elif isinstance(x, torch.Tensor):
            t = x.detach().cpu().contiguous()
            h.update(f"T{t.dtype}{tuple(t.shape)}".encode())
            h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
        else:
            h.update(repr(x).encode())

    walk(obj)
    return h.hexdigest()


def on_host(x: Any) -> Any:
    """``x`` with every tensor in it (nested dicts, lists, tuples) moved to the CPU."""
    if isinstance(x, torch.Tensor):
        return x.detach().cpu()
    if isinstance(x, dict):
        return {k: on_host(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return type(x)(on_host(v) for v in x)
    return x


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (with its digest) to ``path`` and refresh ``latest.pt`` in the same folder, atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    body = on_host({"format": FORMAT, **payload})
    torch.save({**body, "sha256": digest(body)}, tmp)
    os.replace(tmp, path)
    latest_tmp = path.with_name("latest.pt.part")
    shutil.copyfile(path, latest_tmp)
    os.replace(latest_tmp, path.with_name("latest.pt"))
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint; ValueError naming the file when it is not one."""
    return read_checkpoint(path)[0]


def read_checkpoint(path: str | Path) -> tuple[dict[str, Any], str]:
    """(the checkpoint, the SHA-256 of the file's bytes): one read, so the digest is of what was loaded
    even when the file is replaced meanwhile; ValueError naming the file when it is not one."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such checkpoint file")
    raw = path.read_bytes()
    head = raw[:4]
    if head != b"PK\x03\x04":  # torch.save writes a zip archive
        what = "an empty file" if not head else "not a torch checkpoint (no zip archive)"
        raise ValueError(f"{path} is {what}")
    try:
        ck = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds for a damaged file
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise ValueError(f"{path} is not a readable checkpoint: {type(exc).__name__}: {first[:200]}") from None
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        raise ValueError(f"{path} is not an ssrl checkpoint (format {ck.get('format') if isinstance(ck, dict) else None!r})")
    stored = ck.pop("sha256", None)
    if stored is not None and stored != digest(ck):
        raise ValueError(f"{path} is damaged: its content does not match its SHA-256 digest")
    return ck, hashlib.sha256(raw).hexdigest()
