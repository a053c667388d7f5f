"""Where the learner computes: ``auto`` (the first CUDA GPU when there is one, else the CPU), ``cpu`` or ``cuda[:N]``.

Models are built on the CPU (the same initial weights on every device) and moved; the
datasets go onto the device once, batches are drawn there by a generator of that device,
and nothing inside an update returns to the host (losses stay tensors until logged).
Checkpoints and teacher caches hold CPU tensors, so a run written on a GPU evaluates and
serves identically on the CPU (policy_node stays NumPy).

The device is where a run happens, not what it is: it is not part of a run's config, a
trial's key or a teacher's cache key (a GPU computes the same protocol with other rounding).
"""

from __future__ import annotations

import re

import numpy as np
import torch

from ssrl_core.config import DEVICE_CHOICES


def parse_device(spec: str | None) -> tuple[str, int]:
    """(``auto``, ``cpu`` or ``cuda``, the GPU index) of a device name; ValueError for a name that is none of them."""
    text = (spec or "auto").strip().lower()
    if text in ("auto", "cpu"):
        return text, 0
    m = re.fullmatch(r"cuda(?::(\d+))?", text)
    if m is None:
        raise ValueError(f"unknown device {spec!r}; expected {DEVICE_CHOICES}")
    return "cuda", int(m.group(1) or 0)


def resolve_device(spec: str | torch.device | None = "auto") -> torch.device:
    """The torch device named by ``spec``; ValueError naming the problem for a device that is not there."""
    if isinstance(spec, torch.device):
        return spec
    kind, index = parse_device(spec)
    if kind == "auto":
        return torch.device("cuda:0") if torch.cuda.is_available() else torch.device("cpu")
    if kind == "cpu":
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise ValueError(f"device {spec!r} asked for, but torch sees no CUDA GPU on this machine (use auto or cpu)")
    if index >= torch.cuda.device_count():
        raise ValueError(f"device {spec!r} asked for, but this machine has {torch.cuda.device_count()} CUDA GPU(s)")
    return torch.device(f"cuda:{index}")


def describe(device: torch.device) -> str:
    """``cpu`` or ``cuda:0 (NVIDIA H100 80GB HBM3)``: what a result records of where it ran."""
    if device.type == "cuda":
        return f"{device} ({torch.cuda.get_device_name(device)})"
    return str(device)


def generator(device: torch.device, seed: int) -> torch.Generator:
    """A random generator on ``device`` seeded with ``seed`` (on the CPU: the generator used before devices existed)."""
    return torch.Generator(device=device).manual_seed(seed)


def tensor(x: np.ndarray, device: torch.device, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """``x`` as a tensor on ``device`` (copied there once)."""
    return torch.as_tensor(x, dtype=dtype).to(device)


def host(x: torch.Tensor) -> np.ndarray:
    """A tensor's values as a NumPy array on the host."""
    return x.detach().cpu().numpy()
