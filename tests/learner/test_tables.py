"""A tiny method grid on a local Ray instance: table files, seeds aggregated, cache reused."""

from __future__ import annotations

import csv

import pytest

from ssrl_core.tables import TABLES, grid, run_grid, trial_summary, write_table
from tests.learner.synthetic import write_task_folder


@pytest.mark.slow
def test_tiny_grid_on_local_ray(tmp_path):
    bags = write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=2, episodes=3, length=30)
    trials = grid("ablations", str(bags), "smoke", [0, 1], steps=30, eval_interval=30)
    assert len(trials) == 2 * len(TABLES["ablations"]["rows"]) and len({t.key for t in trials}) == len(trials)
    results = run_grid(trials, str(tmp_path / "cache"), num_cpus=2)
    assert not any(r["cached"] for r in results)
    summary = trial_summary(trials, results)
    assert [(s["label"], s["seed"]) for s in summary] == [(t.label, t.config["seed"]) for t in trials]
    assert all(s["seconds"] > 0 for s in summary)
    md = write_table("ablations", trials, results, tmp_path / "tables", "t3")
    text = md.read_text()
    for label, _, _ in TABLES["ablations"]["rows"]:
        assert f"| {label} |" in text
    assert "±" in text and (tmp_path / "tables" / "t3-curves.png").stat().st_size > 0
    rows = list(csv.DictReader(open(tmp_path / "tables" / "t3.csv")))
    assert [r["method"] for r in rows] == [label for label, _, _ in TABLES["ablations"]["rows"]]
    assert all(r["seeds"] == "2" for r in rows)
    # A second run trains nothing: every trial comes from the cache (no Ray start needed).
    again = run_grid(trials, str(tmp_path / "cache"))
    assert all(r["cached"] for r in again) and [r["PER"] for r in again] == [r["PER"] for r in results]
    with pytest.raises(ValueError, match="unknown table"):
        grid("table-9", str(bags), "smoke", [0])
