"""benchmarks/diagnose_hold.py: the sets of states a head is probed on, its change there, and the report's means."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import torch

_spec = importlib.util.spec_from_file_location(
    "diagnose_hold", Path(__file__).resolve().parents[2] / "benchmarks" / "diagnose_hold.py")
dh = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(dh)


def _line(label, seed, k, j, before, after, own=0.2):
    return {"label": label, "seed": seed, "k": k, "j": j,
            "change": {"own_path": own, "model_path": 0.1, "buffer": 0.01, "jitter": 0.05},
            "distance": {"buffer": 4.0, "model_path": 3.0, "jitter": 2.0, "data": 1.5}, "teacher_to_data": 0.5,
            "return_before": before, "return_after": after, "zero_action": -300.0 - seed, "uniform_random": -400.0}


def test_the_summary_sums_a_heads_loss_over_later_tasks_and_averages_over_seeds():
    lines = [_line("SS-RL", 0, 1, 0, -100.0, -150.0), _line("SS-RL", 0, 2, 0, -150.0, -170.0, own=0.4),
             _line("SS-RL", 1, 1, 0, -100.0, -110.0), _line("SS-RL", 1, 2, 0, -110.0, -100.0, own=0.4),
             _line("EWC", 0, 1, 0, -100.0, -999.0)]
    # a set no record has (no --generator run) is shown as –; one only some records have is their mean
    lines[0]["change"]["generated"], lines[0]["distance"]["generated"] = 0.08, 1.0
    lines[1]["change"]["generated"], lines[1]["distance"]["generated"] = 0.04, 3.0
    report = dh.render(lines, ["SS-RL", "EWC"]).splitlines()
    # seed 0 loses 70 over tasks 1-2, seed 1 loses 0: 35 on average; changes are means over the four records
    # head 0 ends at -170 (seed 0, after task 2) and -100 (seed 1): -135 on average, beside the floors' means
    ss_rl = ("| SS-RL | 0 | 4 | 0.3000 | 0.1000 | 0.0100 | 0.0500 | 0.0600 | 3.00 | 4.00 | 3.00 | 2.00 | 2.00 | 1.50 | 0.50 | "
             "35.0 | -135.0 | *-300.5* | *-400.0* |")
    ewc = ("| EWC | 0 | 1 | 0.2000 | 0.1000 | 0.0100 | 0.0500 | – | 2.00 | 4.00 | 3.00 | 2.00 | – | 1.50 | 0.50 | 899.0 | "
           "-999.0 | *-300.0* | *-400.0* |")
    assert report.index(ss_rl) < report.index(ewc)  # in the order of the rows asked for
    reversed_rows = dh.render(lines, ["EWC", "SS-RL"]).splitlines()
    assert reversed_rows.index(ewc) < reversed_rows.index(ss_rl)


def test_probe_sets_are_the_own_path_the_model_path_from_the_buffer_and_the_jittered_buffer(tmp_path):
    from ssrl_core.bag import load_task_folder
    from ssrl_core.baselines.cril import dynamics_from_state, model_rollout
    from ssrl_core.baselines.replay import jitter_sigma
    from ssrl_core.checkpoint import load_checkpoint
    from ssrl_core.config import LearnConfig
    from ssrl_core.continual import ContinualLearner
    from ssrl_core.policy import MultiHeadPolicy
    from tests.learner.synthetic import write_task_folder

    bags = write_task_folder(tmp_path / "bags", n_tasks=2, episodes=4, length=40)
    cfg = LearnConfig.for_scale("smoke", method="ss-rl-pathhold", steps=80, eval_interval=80)
    ContinualLearner(bags, tmp_path / "run", cfg, progress=False).run()
    ck0 = load_checkpoint(tmp_path / "run" / "checkpoints" / "task0-phase3.pt")
    end = load_checkpoint(tmp_path / "run" / "checkpoints" / "latest.pt")
    pi0, pi1 = (MultiHeadPolicy.from_checkpoint_state(c["policy"]) for c in (ck0, end))
    seq, data = load_task_folder(bags)
    model = dynamics_from_state(end["method_state"]["pathhold"]["0"], cfg.baselines.generator_hidden, "cpu")
    buffer = ck0["buffers"]["0"]["obs"].numpy()
    sets = dh.probe_sets(pi0, 0, buffer, data[0].obs, model, cfg, seq[0])
    norm = pi0.normalizers[0]
    assert np.allclose(sets["buffer"], norm(buffer), atol=1e-6)
    assert np.allclose(sets["data"], norm(data[0].obs), atol=1e-6)
    assert len(sets["own_path"]) == cfg.eval_episodes * cfg.max_episode_steps  # cheetah episodes never end early
    reached, _ = model_rollout(model, lambda s: pi0(s, 0), torch.from_numpy(sets["buffer"]), cfg.baselines.cril_rollout)
    assert np.array_equal(sets["model_path"], reached.reshape(-1, buffer.shape[1]).numpy())
    assert len(sets["jitter"]) == dh.JITTER_POOL
    sigma = jitter_sigma(norm(data[0].obs), sets["buffer"])
    spread = np.sqrt(((sets["jitter"][:, None, :] - sets["buffer"][None]) ** 2).sum(-1)).min(1).mean()
    assert 0.3 * sigma * math.sqrt(buffer.shape[1]) < spread < 1.5 * sigma * math.sqrt(buffer.shape[1])
    # a head that did not change moved nowhere; task 1 moved head 0 somewhere
    assert dh.moved(pi0, pi0, 0, sets["own_path"]) == 0.0
    assert dh.moved(pi0, pi1, 0, sets["model_path"]) > 0.0
    with torch.no_grad():
        s = torch.from_numpy(sets["buffer"])
        assert dh.moved(pi0, pi1, 0, sets["buffer"]) == pytest.approx(float(((pi1(s, 0) - pi0(s, 0)) ** 2).mean()))
    # without a model no model path; with a VAE of D_0 its pool, drawn with a fixed seed
    from ssrl_core.baselines.generative import StateVAE, vae_from_state, vae_state

    vae = StateVAE(buffer.shape[1], cfg.baselines.generator_hidden)
    saved = vae_state(vae)
    other = dh.probe_sets(pi0, 0, buffer, data[0].obs, None, cfg, seq[0], vae_from_state(saved, cfg.baselines.generator_hidden))
    assert "model_path" not in other and "model_path" not in dh.probe_sets(pi0, 0, buffer, data[0].obs, None, cfg, seq[0])
    assert np.array_equal(other["generated"], vae.sample(dh.JITTER_POOL, torch.Generator().manual_seed(0)).numpy())
    assert np.array_equal(other["jitter"], sets["jitter"]) and np.array_equal(other["own_path"], sets["own_path"])


def test_pool_places_measure_both_ways_and_a_pool_on_one_corner_of_the_data_reaches_little_of_it():
    data = np.array([[0.0, 0.0], [10.0, 0.0]], dtype=np.float32)
    sets = {"data": data, "buffer": np.array([[0.0, 1.0]], dtype=np.float32),
            "jitter": np.array([[0.0, 0.0], [10.0, 0.0]], dtype=np.float32)}
    places = dh.pool_places(sets)
    assert set(places) == {"buffer", "jitter"}, "no generated pool, no entry"
    assert places["buffer"]["to_data"] == pytest.approx(1.0)  # its one state lies 1 from D_j's nearest
    assert places["buffer"]["from_data"] == pytest.approx((1.0 + math.sqrt(101.0)) / 2)  # the far state is not reached
    assert places["jitter"] == {"to_data": 0.0, "from_data": 0.0}
    line = {**_line("SS-RL", 0, 1, 0, -1.0, -1.0), "pools": places}
    assert "| SS-RL | 0 | 1.00 | 5.52 | 0.00 | 0.00 | – | – |" in dh.render([line], ["SS-RL"])
