"""Continual-learning methods plugged into the loop of :mod:`ssrl_core.continual`, one file each."""

from __future__ import annotations

from typing import Any

from ssrl_core.baselines.base import ContinualMethod, TaskContext

from ssrl_core.baselines.cril import CRIL
from ssrl_core.baselines.ewc import EWC
from ssrl_core.baselines.generative import DGR
from ssrl_core.baselines.packnet import PackNet
from ssrl_core.baselines.replay import SSRL, SSRLAnchored, SSRLCoverage, SSRLJitter, SSRLJitterMix, SSRLJitterNoMBTS, SSRLNoMBTS, SSRLNoPCA, SSRLOwnPath, SSRLPathHold, SSRLSimHold, SSRLSimHoldMix, SSRLVAEHold, VanillaER
from ssrl_core.baselines.tdgr import TDGR
from ssrl_core.config import BaselineConfig

SEQUENTIAL = {cls.name: cls for cls in (SSRL, ContinualMethod, EWC, PackNet, DGR, TDGR, CRIL, VanillaER, SSRLNoPCA, SSRLNoMBTS,
                                           SSRLCoverage, SSRLAnchored, SSRLOwnPath, SSRLJitter,
                                           SSRLJitterNoMBTS, SSRLPathHold, SSRLJitterMix, SSRLVAEHold, SSRLSimHold,
                                           SSRLSimHoldMix)}
"""Methods that learn the tasks one after another (Multitask is the loop's joint mode), and the ``ss-rl-simhold``
and ``ss-rl-simhold-mix`` diagnostics."""


def make_method(cfg: Any, obs_dim: int, act_dim: int, device: Any = None) -> ContinualMethod:
    """The method object named by ``cfg.method``, its models on ``device`` (default: the CPU)."""
    cls = SEQUENTIAL[cfg.method]
    if cls is CRIL:
        method = CRIL(cfg, obs_dim, act_dim)
    elif cls in (DGR, TDGR):
        method = cls(cfg, obs_dim)
    else:
        method = cls(cfg)
    if device is not None:
        method.device = device
    return method


__all__ = ["BaselineConfig", "ContinualMethod", "TaskContext", "SEQUENTIAL", "make_method"]
