"""The full continual loop at smoke scale on the shipped bags: all phases, outputs, resume."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ssrl_core.checkpoint import load_checkpoint
from ssrl_core.config import LearnConfig
from ssrl_core.continual import ContinualLearner
from ssrl_core.policy import MultiHeadPolicy

BAGS = Path(__file__).resolve().parents[2] / "bags" / "cheetah-vel" / "mr"


@pytest.mark.slow
def test_smoke_run_all_phases_and_resume_matches(tmp_path):
    cfg = LearnConfig.for_scale("smoke")
    events = []
    full = ContinualLearner(BAGS, tmp_path / "full", cfg, on_event=lambda k, i: events.append((k, i)), progress=False).run()
    assert [(i["task"], i["phase"]) for k, i in events if k == "phase_end"] == [(t, p) for t in range(5) for p in (1, 2, 3)]
    for name in ("results.json", "results.md", "curves.png", "config.json"):
        assert (tmp_path / "full" / name).stat().st_size > 0
    assert len(full["matrix"]) == 5 and all(full["matrix"][4][j] is not None for j in range(5))
    assert set(full["curves"]) == {f"cheetah-vel-{j}" for j in range(5)}
    assert all(v["events"] >= 0 and "return_D_hat" in v for v in full["stitching"].values())
    assert json.loads((tmp_path / "full" / "config.json").read_text())["config"] == cfg.to_dict()
    ck = load_checkpoint(tmp_path / "full" / "checkpoints" / "latest.pt")
    assert MultiHeadPolicy.from_checkpoint_state(ck["policy"]).tasks == [0, 1, 2, 3, 4]
    assert sorted(ck["buffers"]) == ["0", "1", "2", "3", "4"]
    assert ck["sequence"]["family"] == "cheetah-vel" and ck["config"]["method"] == "ss-rl"

    # Stop in the middle of task 2, phase 1 (as Ctrl-C would), then resume in a new learner.
    seen = []
    def stop_midway() -> bool:
        return len(seen) >= 7  # 6 checkpoints written + the start of task 2's phase 1
    interrupted = ContinualLearner(BAGS, tmp_path / "resumed", cfg, progress=False, should_stop=stop_midway,
                                   on_event=lambda k, i: seen.append(k) if k in ("checkpoint", "phase_start") and len(seen) < 7 else None)
    assert interrupted.run() == {"stopped": True}
    last = load_checkpoint(tmp_path / "resumed" / "checkpoints" / "latest.pt")["progress"]
    assert last["phase"] in (1, 2, 3) and last["task"] <= 2
    resumed = ContinualLearner(BAGS, tmp_path / "resumed", cfg, progress=False).run()
    assert resumed["matrix"] == full["matrix"]
    assert resumed["curves"] == full["curves"]
    assert resumed["PER"] == full["PER"] and resumed["BWT"] == full["BWT"]

    with pytest.raises(ValueError, match="another config"):
        ContinualLearner(BAGS, tmp_path / "resumed", LearnConfig.for_scale("smoke", seed=1), progress=False).run()
