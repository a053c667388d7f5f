"""The ``device`` setting: auto on a machine without a GPU computes exactly what the CPU does, names
the device it used, refuses devices that are not there, and keeps every update on the device."""

from __future__ import annotations

import pytest
import torch

from ssrl_core.checkpoint import digest, load_checkpoint, on_host
from ssrl_core.config import LearnConfig
from ssrl_core.continual import ContinualLearner
from ssrl_core.device import resolve_device
from ssrl_core.tables import _ray_device
from ssrl_core.td3bc import TD3BC
from tests.learner.synthetic import write_task_folder

NO_GPU = not torch.cuda.is_available()


@pytest.mark.skipif(not NO_GPU, reason="auto picks the GPU on this machine")
@pytest.mark.parametrize("method", ["ss-rl", "cril", "multitask"])
def test_auto_without_gpu_is_the_cpu_run_bit_for_bit(tmp_path, method):
    bags = write_task_folder(tmp_path / "data", n_tasks=2)
    cfg = LearnConfig.for_scale("smoke", method=method, steps=40, teacher_steps=40, eval_interval=20)
    runs = {}
    for device in ("auto", "cpu"):
        results = ContinualLearner(bags, tmp_path / device, cfg, progress=False, teacher_cache=tmp_path / f"t-{device}",
                                   device=device).run()
        ck = load_checkpoint(tmp_path / device / "checkpoints" / "latest.pt")
        runs[device] = (results["matrix"], results["curves"], digest(ck["policy"]["weights"]), digest(ck["buffers"]),
                        digest(ck["method_state"]))
        assert results["device"] == "cpu"
    assert runs["auto"] == runs["cpu"]


def test_devices_that_are_not_there_are_refused_with_one_line():
    assert resolve_device("CPU") == torch.device("cpu")
    with pytest.raises(ValueError, match="unknown device 'gpu'"):
        resolve_device("gpu")
    if NO_GPU:
        with pytest.raises(ValueError, match="no CUDA GPU"):
            resolve_device("cuda:0")
    with pytest.raises(ValueError, match="no CUDA GPU|has 1|GPU\\(s\\)"):
        resolve_device(f"cuda:{max(torch.cuda.device_count(), 1) + 7}")


def test_ray_trials_ask_for_a_gpu_only_where_the_cluster_has_one():
    assert _ray_device("auto", {"CPU": 16}) == (0, "cpu")
    assert _ray_device("auto", {"CPU": 16, "GPU": 2}) == (1, "cuda")
    assert _ray_device("cpu", {"CPU": 16, "GPU": 2}) == (0, "cpu")
    assert _ray_device("cuda:1", {"CPU": 16, "GPU": 2}) == (1, "cuda")
    with pytest.raises(ValueError, match="no GPU"):
        _ray_device("cuda", {"CPU": 16})
    with pytest.raises(ValueError, match="unknown device"):
        _ray_device("tpu", {"CPU": 16, "GPU": 1})


def test_an_update_returns_its_losses_as_tensors_and_checkpoints_hold_host_tensors():
    agent = TD3BC(4, 2)
    o, a = torch.randn(8, 4), torch.rand(8, 2) * 2 - 1
    losses = agent.update(o, a, torch.ones(8), o, torch.zeros(8))
    assert all(isinstance(v, torch.Tensor) and v.dim() == 0 for v in vars(losses).values())  # no .item() per update
    nested = on_host({"w": [torch.ones(2), (torch.zeros(1), 3)], "k": "v"})
    assert nested["w"][0].device.type == "cpu" and nested["w"][1][1] == 3 and nested["k"] == "v"
