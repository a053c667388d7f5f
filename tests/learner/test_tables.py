"""A tiny method grid on a local Ray instance: table files, seeds aggregated, cache reused."""

from __future__ import annotations

import csv
import json
import warnings
from dataclasses import asdict

import numpy as np
import pytest

from ssrl_core.config import TD3BCConfig
from ssrl_core.tables import (TABLES, Trial, against_rows, floors, grid, resolved, run_grid, teacher_sets, trial_files,
                               trial_summary, write_table)
from tests.learner.synthetic import move_folder_once_read, write_task_folder


@pytest.mark.slow
def test_tiny_grid_on_local_ray(tmp_path, monkeypatch):
    bags = write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=2, episodes=3, length=30)
    trials = grid("ablations", str(bags), "smoke", [0, 1], steps=30, eval_interval=30)
    assert len(trials) == 2 * len(TABLES["ablations"]["rows"]) and len({t.key for t in trials}) == len(trials)
    results = run_grid(trials, str(tmp_path / "cache"), num_cpus=2, results_dir=tmp_path / "trials")
    assert not any(r["cached"] for r in results)
    files = sorted((tmp_path / "trials").glob("*.json"))
    assert {f.stem for f in files} == {t.key for t in trials}, "one result file per trial, named by its key"
    record = json.loads(files[0].read_text())
    assert {"matrix", "episodes", "PER", "BWT", "curves", "timings", "config", "teachers", "data"} <= set(record)
    assert isinstance(record["cpu"], str) and record["cpu"], "the CPU a trial ran on is recorded"
    # Every method of one seed distilled the same shared teachers.
    for seed in (0, 1):
        keys = {json.dumps({k: v["key"] for k, v in r["teachers"].items()}) for r in results if r["config"]["seed"] == seed}
        assert len(keys) == 1
    summary = trial_summary(trials, results)
    assert [(s["label"], s["seed"]) for s in summary] == [(t.label, t.config["seed"]) for t in trials]
    assert all(s["seconds"] > 0 for s in summary)
    floor_rows = floors(str(bags), [0, 1], 1, 30, cache=tmp_path / "cache")
    assert len(list((tmp_path / "cache" / "floors").glob("*.json"))) == 2, "one floors file per seed"
    import ssrl_core.evaluate

    def _no_rollouts(*_a, **_k):
        raise AssertionError("cached floors are not rolled out again")

    with monkeypatch.context() as m:
        m.setattr(ssrl_core.evaluate, "task_floors", _no_rollouts)
        assert floors(str(bags), [0, 1], 1, 30, cache=tmp_path / "cache") == floor_rows
        with pytest.raises(AssertionError, match="not rolled out again"):
            floors(str(bags), [0, 1, 2], 1, 30, cache=tmp_path / "cache")  # seed 2 is not cached
    assert set(floor_rows) == {"zero action", "uniform random", "data, mean episode"}
    assert len(floor_rows["zero action"]) == 2 and floor_rows["data, mean episode"] == [30.0]  # reward 1 per step
    md = write_table("ablations", trials, results, tmp_path / "tables", "t3", floor_rows)
    text = md.read_text()
    assert "TD3+BC (α = 2.5) teachers, 120 updates" in text
    assert "*zero action*" in text and "*teachers μ_i on their own tasks (ceiling)*" in text
    for label, _, _ in TABLES["ablations"]["rows"]:
        assert f"| {label} |" in text
    assert "±" in text and (tmp_path / "tables" / "t3-curves.png").stat().st_size > 0
    rows = list(csv.DictReader(open(tmp_path / "tables" / "t3.csv")))
    labels = [label for label, _, _ in TABLES["ablations"]["rows"]]
    assert [r["method"] for r in rows if r["floor"] == "0"] == labels
    assert all(r["seeds"] == "2" for r in rows if r["floor"] == "0")
    # A second run trains nothing: every trial comes from its result file (no Ray start needed), even without the cache.
    import shutil
    shutil.rmtree(tmp_path / "cache")
    again = run_grid(trials, str(tmp_path / "cache"), results_dir=tmp_path / "trials")
    assert all(r["cached"] for r in again) and [r["PER"] for r in again] == [r["PER"] for r in results]
    # --existing: tables of the result files there are; seed 2 has none, and nothing is trained.
    from ssrl_core.cli import main
    from ssrl_core.tables import existing_results

    wider = grid("ablations", str(bags), "smoke", [0, 1, 2], steps=30, eval_interval=30)
    done, found = existing_results(wider, tmp_path / "trials")
    assert {t.key for t in done} == {t.key for t in trials} and all(r["cached"] for r in found)
    assert [r["PER"] for r in found] == [r["PER"] for r in results]
    assert main(["table", "--table", "ablations", "--bags", str(bags), "--scale", "smoke", "--seeds", "5", "--existing",
                 "--results", str(tmp_path / "trials"), "--out", str(tmp_path / "t2")]) == 2, "no result file: one line"
    with pytest.raises(ValueError, match="unknown table"):
        grid("table-9", str(bags), "smoke", [0])


def test_resolved_is_welch_t_of_the_difference():
    assert resolved([10.0, 11.0, 12.0], [0.0, 1.0, 2.0]) == pytest.approx(10 / ((1 / 3 + 1 / 3) ** 0.5))
    assert resolved([1.0, 2.0, 3.0], [1.5, 2.5, 2.0]) < 2, "overlapping seeds do not resolve"
    assert resolved([5.0], [1.0, 2.0, 3.0]) == pytest.approx(3 / (1 / 3) ** 0.5), "a single value counts as exact"
    assert resolved([5.0], [1.0]) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert resolved([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]) == 0.0, "equal exact rows are not resolved (and warn nothing)"
        assert resolved([1.0, 1.0, 1.0], [0.0, 0.0, 0.0]) == float("inf")


def test_trials_take_their_data_from_the_driver_and_a_failing_trial_is_reported(tmp_path, monkeypatch):
    """The data folder disappears once the driver has read it: trials and teachers must not open it.
    One trial raises; the others finish and keep their result files."""
    from ssrl_core.tables import TrialsFailed

    bags = write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=2, episodes=2, length=30)
    trials = grid("methods", str(bags), "smoke", [0], steps=20, eval_interval=20)
    trials = [t for t in trials if t.label in ("Finetune", "SS-RL")]
    broken = Trial("broken", trials[0].bags, {**trials[0].config, "lambda_r": -1.0})  # refused by validate()
    for t in trials + [broken]:
        assert t.key  # hashed while the folder is there
    move_folder_once_read(monkeypatch)  # any later open of the path fails
    with pytest.raises(TrialsFailed, match=r"1 of 3 trials failed .*broken \(seed 0\): ValueError: lambda_r must be >= 0"):
        run_grid(trials + [broken], str(tmp_path / "cache"), num_cpus=2, results_dir=tmp_path / "trials")
    assert not bags.exists()
    assert {f.stem for f in (tmp_path / "trials").glob("*.json")} == {t.key for t in trials}
    assert len(list((tmp_path / "cache" / "teachers").glob("*.pt"))) == 2, "the teachers came home to the driver"


def _table_trial(tmp_path, label: str, seed: int):
    """A trial with just the config fields a table's header reads (for tables built from hand-made results)."""
    return Trial(label, str(tmp_path / "cheetah-vel" / "mr"), {"seed": seed, "teacher": asdict(TD3BCConfig()),
                                                               "teacher_steps": 1, "schedule": "sequential",
                                                               "steps": 1, "batch_size": 1, "buffer_size": 1,
                                                               "eval_episodes": 1})


def test_only_rows_of_three_seeds_take_part_in_a_resolved_ordering(tmp_path):
    def result(per: float) -> dict:
        return {"family": "cheetah-vel", "PER": per, "BWT": 0.0, "matrix": [[per]], "curves": {"t": [[0, per]]}}

    rows = [("high", [100.0, 101.0, 102.0]), ("low", [0.0, 1.0, 2.0]), ("two seeds", [500.0, 501.0])]
    trials = [_table_trial(tmp_path, label, s) for label, values in rows for s in range(len(values))]
    results = [result(v) for _, values in rows for v in values]
    text = write_table("methods", trials, results, tmp_path, "t", {"data, mean episode": [-5.0]}).read_text()
    main_table = text.split("\n## ")[0]  # the per-task section below has its own line per row
    lines = {line.split(" | ")[0].strip("| *"): line for line in main_table.splitlines() if line.startswith("| ")}
    assert "| low; data, mean episode |" in lines["high"], "three seeds each: resolved; labels with commas stay readable"
    assert lines["two seeds"].split(" | ")[4] == "", "a row of two seeds resolves nothing, however far apart"
    assert "two seeds" not in lines["high"] and "at least 3 seeds" in text
    assert lines["low"].split(" | ")[-1] == "0: 0.0, 1: 1.0, 2: 2.0 |", "each seed's PER, by seed"
    assert lines["data, mean episode"].split(" | ")[-1] == " |", "a floor has no seeds of its own here"


def test_against_another_table_gives_each_rows_welch_t_and_skips_shared_rows(tmp_path):
    """An ablation row tested against a methods table's rows: t of PER and of BWT, bold past 2; rows both tables hold
    (SS-RL) and rows of fewer than 3 seeds take no part."""
    def result(per: float, bwt: float) -> dict:
        return {"family": "cheetah-vel", "PER": per, "BWT": bwt, "matrix": [[per]], "curves": {"t": [[0, per]]}}

    def trial(label: str, seed: int, method: str) -> Trial:
        t = _table_trial(tmp_path, label, seed)
        return Trial(label, t.bags, {**t.config, "method": method})  # the method sets the key, as in a grid

    rows = [("variant", [10.0, 11.0, 12.0], [5.0, 6.0, 7.0]), ("SS-RL", [0.0, 1.0, 2.0], [0.0, 1.0, 2.0])]
    trials = [trial(label, s, label) for label, p, _ in rows for s in range(3)]
    results = [result(p, b) for _, ps, bs in rows for p, b in zip(ps, bs)]
    other = (("Multitask", [20.0, 21.0, 22.0]), ("SS-RL", [0.0, 1.0, 2.0]), ("SS-RL by another name", [0.0, 1.0, 2.0]),
             ("PackNet", [9.0, 9.5]))
    other_trials = [trial(label, s, "SS-RL" if label.startswith("SS-RL") else label)
                    for label, ps in other for s in range(len(ps))]
    other_results = [result(p, 0.0 if label == "Multitask" else 1.0) for label, ps in other for p in ps]
    other_results[0]["BWT"] = None  # Multitask has no BWT: its BWT cell is not computable
    against = {"methods": against_rows(other_trials, other_results)}
    assert against["methods"]["Multitask"][:2] == ([20.0, 21.0, 22.0], [0.0, 0.0])
    text = write_table("ablations", trials, results, tmp_path, "t", against=against).read_text()
    section = text[text.index("## Against the rows of the Comparison (Tables I/II) table"):text.index("## Per task")]
    header = next(line for line in section.splitlines() if line.startswith("| row |"))
    assert header == "| row | Multitask | PackNet |", "SS-RL's trials are in both tables: not tested against themselves"
    lines = {line.split(" | ")[0].strip("| "): line for line in section.splitlines() if line.startswith("| ")}
    # variant - Multitask: PER means 11 - 21 over a standard error of sqrt(1/3 + 1/3)
    assert lines["variant"] == f"| variant | **{-10 / (2 / 3) ** 0.5:+.2f}** / – | – / – |"
    assert lines["SS-RL"].startswith("| SS-RL | **-")
    assert "Against" not in write_table("ablations", trials, results, tmp_path, "u").read_text()


def test_the_ceiling_counts_each_teacher_set_once_and_a_retrained_set_apart(tmp_path):
    """Two rows of seed 0 share their teachers (one sample); seed 1's teachers, retrained elsewhere, differ between rows."""
    def result(seed: int, teacher_return: float) -> dict:
        return {"family": "cheetah-vel", "PER": 1.0, "BWT": 0.0, "matrix": [[1.0]], "curves": {"t": [[0, 1.0]]},
                "config": {"seed": seed}, "teachers": {"t": {"key": "same", "return": teacher_return}}}

    trials = [_table_trial(tmp_path, label, s) for label in ("a", "b") for s in (0, 1)]
    results = [result(0, 10.0), result(1, 20.0), result(0, 10.0), result(1, 40.0)]
    assert list(teacher_sets(results).values()) == [10.0, 20.0, 40.0]
    text = write_table("methods", trials, results, tmp_path, "t").read_text()
    ceiling = next(line for line in text.splitlines() if "(ceiling)" in line)
    assert ceiling.split(" | ")[1:3] == ["3", "23.3 ± 15.3"]
    assert "1 seed(s) were distilled from teachers retrained" in text
    assert "retrained" not in write_table("methods", trials[:2], results[:2], tmp_path, "u").read_text()


def test_the_grid_takes_its_teacher_budget_from_the_family_the_data_record(tmp_path):
    from ssrl_core.config import BENCH_TEACHER_STEPS

    for family in ("ant-dir", "walker-dir"):
        bags = write_task_folder(tmp_path / family / "mr", n_tasks=1, episodes=1, length=5, family=family)
        budgets = {t.config["teacher_steps"] for t in grid("methods", str(bags), "bench", [0])}
        assert budgets == {BENCH_TEACHER_STEPS[family]}, family
    with pytest.raises(ValueError, match="no such data folder"):
        grid("methods", str(tmp_path / "absent"), "bench", [0])


def test_buffer_table_keeps_the_papers_ratios_at_each_scale(tmp_path):
    """Table IV's rows: the paper's sizes at paper scale, scaled by the bench buffer (20 of the paper's 150) at
    bench, candidates in proportion; the 150 row is the scale's own SS-RL trial (one key, one result file)."""
    bags = str(write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=2, episodes=3, length=30))
    sizes = {sc: {t.label: (t.config["buffer_size"], t.config["candidates"]) for t in grid("buffer", bags, sc, [0])}
             for sc in ("paper", "bench")}
    assert sizes["paper"] == {f"SS-RL, buffer {n}": (n, 4 * n) for n in (50, 100, 150, 200, 300)}
    assert sizes["bench"] == {"SS-RL, buffer 50": (7, 28), "SS-RL, buffer 100": (13, 52), "SS-RL, buffer 150": (20, 80),
                              "SS-RL, buffer 200": (27, 108), "SS-RL, buffer 300": (40, 160)}
    for sc in ("paper", "bench"):
        main = {t.label: t.key for t in grid("methods", bags, sc, [0])}["SS-RL"]
        assert {t.label: t.key for t in grid("buffer", bags, sc, [0])}["SS-RL, buffer 150"] == main


def test_anchor_rows_change_only_the_trunk_anchor_weight_and_the_1e4_row_is_the_ablation_trial(tmp_path):
    """The ``anchor`` rows set ``baselines.ewc_lambda`` of ss-rl-anchored and keep the scale's other baseline settings;
    λ = 1e4 (the default) is the ablation table's trunk-anchor trial, one key, one result file."""
    bags = str(write_task_folder(tmp_path / "cheetah-vel" / "m", n_tasks=2, episodes=3, length=30))
    for sc in ("smoke", "bench"):
        rows = {t.label: t for t in grid("anchor", bags, sc, [0])}
        assert {t.config["baselines"]["ewc_lambda"] for t in rows.values()} == {1e1, 1e2, 1e3, 1e4}
        assert {t.config["method"] for t in rows.values()} == {"ss-rl-anchored"}
        default = {t.label: t for t in grid("ablations", bags, sc, [0])}["SS-RL+ (trunk anchor; not the paper's)"]
        for t in rows.values():
            assert {k: v for k, v in t.config["baselines"].items() if k != "ewc_lambda"} == \
                {k: v for k, v in default.config["baselines"].items() if k != "ewc_lambda"}, sc
        assert rows["SS-RL+ (trunk anchor, λ = 10000; not the paper's)"].key == default.key
        assert len({t.key for t in rows.values()}) == 4


def test_the_per_task_section_splits_per_and_bwt_by_head(tmp_path):
    """Each head's final return and loss, means over seeds, PER and BWT their means; Multitask's missing diagonal
    is '–'; the teachers' and the floors' per-task rows beside them; the same numbers in the CSV."""
    from ssrl_core.metrics import per_bwt

    def result(matrix: list, teacher_returns: tuple, seed: int) -> dict:
        per, bwt = per_bwt(matrix)
        return {"family": "cheetah-vel", "PER": per, "BWT": bwt, "matrix": matrix, "curves": {"t": [[0, per]]},
                "config": {"seed": seed}, "teachers": {f"t{i}": {"return": v} for i, v in enumerate(teacher_returns)}}

    seq = [[[10.0, None], [4.0, 20.0]], [[12.0, None], [8.0, 30.0]]]  # head 0 loses 6 and 4: 5 on average
    joint = [[None, None], [9.0, 25.0]]
    trials = [_table_trial(tmp_path, label, s) for label in ("SS-RL", "Multitask") for s in (0, 1)]
    results = [result(m, (100.0, 200.0 + 10 * s), s) for s, m in enumerate(seq)] + [result(joint, (100.0, 200.0), 0),
                                                                                     result(joint, (100.0, 210.0), 1)]
    text = write_table("methods", trials, results, tmp_path, "t",
                       floor_tasks={"zero action": [-1.0, -2.0], "wrong length": [0.0]}).read_text()
    section = text[text.index("## Per task"):]
    lines = {line.split(" | ")[0].strip("| *"): line for line in section.splitlines() if line.startswith("| ")}
    assert lines["row"] == "| row | final 0 | final 1 | lost 0 |"
    assert lines["SS-RL"] == "| SS-RL | 6.0 | 25.0 | 5.0 |", "means over seeds"
    assert float(lines["SS-RL"].split(" | ")[3].rstrip(" |")) == np.mean([r["BWT"] for r in results[:2]])
    assert lines["Multitask"] == "| Multitask | 9.0 | 25.0 | – |"
    assert lines["teachers μ_i on their own tasks (ceiling)"].startswith("| *teachers μ_i on their own tasks (ceiling)* | 100.0 | 205.0 |")
    assert lines["zero action"].startswith("| *zero action* | -1.0 | -2.0 |") and "wrong length" not in lines
    rows = list(csv.DictReader(open(tmp_path / "t-tasks.csv")))
    assert {(r["row"], r["kind"], r["task"]): r["mean"] for r in rows}[("SS-RL", "lost", "0")] == "5.0"
    assert {(r["row"], r["kind"], r["task"]): r["mean"] for r in rows}[("Multitask", "lost", "0")] == ""
    assert [r["row"] for r in rows if r["floor"] == "1"] == ["teachers μ_i on their own tasks (ceiling)"] * 2 + ["zero action"] * 2


def test_a_table_names_the_cpus_its_trials_ran_on_and_warns_when_they_differ(tmp_path):
    def result(cpu: str | None) -> dict:
        return {"family": "cheetah-vel", "PER": 1.0, "BWT": 0.0, "matrix": [[1.0]], "curves": {"t": [[0, 1.0]]},
                **({"cpu": cpu} if cpu else {})}

    trials = [_table_trial(tmp_path, "a", s) for s in range(3)]
    one = write_table("methods", trials, [result("X (family 1, model 2, avx2)")] * 3, tmp_path, "one").read_text()
    assert "Trials ran on: X (family 1, model 2, avx2) (3 trials)." in one and "CPU types" not in one
    mixed = write_table("methods", trials, [result("X"), result("Y"), result(None)], tmp_path, "mixed").read_text()
    assert "**The trials ran on 3 CPU types**: X (1 trial), Y (1 trial), not recorded (1 trial)." in mixed
    assert "ceiling" not in one and "ceiling" not in mixed, "no teacher records, nothing said of them"


def test_a_table_names_the_cpu_of_the_teachers_records_where_it_is_not_the_trials(tmp_path):
    def results(teacher_cpu: str | None) -> list[dict]:
        info = {"return": 1.0, **({"cpu": teacher_cpu} if teacher_cpu else {})}
        return [{"family": "cheetah-vel", "PER": 1.0, "BWT": 0.0, "matrix": [[1.0]], "curves": {"t": [[0, 1.0]]},
                 "cpu": "X", "config": {"seed": seed}, "teachers": {"cheetah-vel-0": info}} for seed in range(3)]

    trials = [_table_trial(tmp_path, "a", s) for s in range(3)]
    other = write_table("methods", trials, results("W"), tmp_path, "other").read_text()
    assert "Trials ran on: X (3 trials). The teachers' ceiling is their own-task returns as recorded where they " \
           "were trained (W), not on the trials' CPU" in other
    for same in ("X", None):
        text = write_table("methods", trials, results(same), tmp_path, "same").read_text()
        assert "Trials ran on: X (3 trials).\n" in text and "where they were trained" not in text


def test_trial_files_are_the_key_named_files_only(tmp_path):
    for name in ("0123456789abcdef.json", "fedcba9876543210.json", "replay-diagnostics-walker-dir-mr.json",
                 "0123456789ABCDEF.json", "0123456789abcde.json", "README.md"):
        (tmp_path / name).write_text("[]")
    assert [p.name for p in trial_files(tmp_path)] == ["0123456789abcdef.json", "fedcba9876543210.json"]


def test_deadline_is_the_next_occurrence_of_a_utc_time_and_a_bad_one_is_refused():
    from ssrl_core.tables import deadline_at

    now = 1_766_400_000.0  # 2025-12-22 10:40:00 UTC
    assert deadline_at("15:08", now) == now + (4 * 60 + 28) * 60
    assert deadline_at("10:39", now) == now - 60 + 86400, "a time already past today is tomorrow's"
    for bad in ("25:00", "3pm", "15:8", ""):
        with pytest.raises(ValueError, match="--deadline"):
            deadline_at(bad, now)


def test_estimates_come_from_finished_trials_on_the_same_data(tmp_path):
    from ssrl_core.tables import RELATIVE_COST, folder_hash, trial_estimates

    bags = write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=2, episodes=2, length=30)
    other = write_task_folder(tmp_path / "walker-dir" / "mr", n_tasks=2, episodes=2, length=20)
    trials = {t.label: t for t in grid("methods", str(bags), "smoke", [0], steps=20)}
    ss, fin = trials["SS-RL"], trials["Finetune"]

    def record(t, wall, data=None):
        return {"data": data or folder_hash(t.bags), "config": t.config, "trial_wall_s": wall}

    elsewhere = record(ss, 999.0, folder_hash(str(other)))
    assert trial_estimates([ss], [elsewhere]) == {ss.key: None}, "another folder's trials say nothing"
    est = trial_estimates([ss, fin], [record(fin, 10.0), record(fin, 30.0), elsewhere])
    assert est[fin.key] == 20.0, "the median of the same method's walls"
    assert est[ss.key] == pytest.approx(20.0 * RELATIVE_COST["ss-rl"] / RELATIVE_COST["finetune"]), "scaled by cost"
    assert trial_estimates([ss], [record(ss, 5.0), record(fin, 100.0)]) == {ss.key: 5.0}, "its own method first"
    here, there = {**record(fin, 40.0), "cpu": "A"}, {**record(fin, 400.0), "cpu": "B"}
    assert trial_estimates([fin], [here, there], cpu="A") == {fin.key: 40.0}, "this CPU's records first"
    assert trial_estimates([fin], [here, there], cpu="C") == {fin.key: 220.0}, "no record of this CPU: all of them"
    assert trial_estimates([fin], [here, there]) == {fin.key: 220.0}


@pytest.mark.slow
def test_a_deadline_starts_only_the_trials_that_can_end_before_it(tmp_path, capsys):
    """ssrl table --deadline: by the wall times of finished trials on the same data, a trial that would end after the
    deadline is not started (no result file, named as not run); one that ends before it runs, and the table holds it."""
    import time

    from ssrl_core.cli import main
    from ssrl_core.machine import cpu_model
    from ssrl_core.tables import folder_hash

    bags = write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=2, episodes=2, length=30)
    results = tmp_path / "trials"
    results.mkdir()
    for n, t in enumerate(grid("methods", str(bags), "smoke", [5], steps=20)):  # finished trials of another seed
        wall = {"Finetune": 10.0, "EWC": 1e6}.get(t.label)
        if wall is not None:  # on this CPU, as the trial the first call runs will be
            record = {"key": f"{n:016x}", "data": folder_hash(str(bags)), "config": t.config, "trial_wall_s": wall,
                      "cpu": cpu_model()}
            (results / f"{n:016x}.json").write_text(json.dumps(record))
    trials = {t.label: t for t in grid("methods", str(bags), "smoke", [0], steps=20)}
    in_an_hour = time.strftime("%H:%M", time.gmtime(time.time() + 3660))
    argv = ["table", "--table", "methods", "--rows", "Finetune,EWC", "--bags", str(bags), "--scale", "smoke",
            "--seeds", "0", "--steps", "20", "--cache", str(tmp_path / "cache"), "--results", str(results),
            "--out", str(tmp_path / "tables"), "--deadline", in_an_hour]
    assert main(argv) == 0
    assert (results / f"{trials['Finetune'].key}.json").exists(), "10 s ends within the hour: it ran"
    assert not (results / f"{trials['EWC'].key}.json").exists(), "about 1e6 s would not: not started"
    text = next((tmp_path / "tables").glob("methods-*.md")).read_text()
    assert "| Finetune |" in text and "| EWC |" not in text
    only_ewc = argv[:argv.index("--rows") + 1] + ["EWC"] + argv[argv.index("--rows") + 2:]
    capsys.readouterr()
    assert main(only_ewc) == 2, "nothing could start and nothing is there: one line, no table"
    assert "--deadline" in (err := capsys.readouterr().err) and "no trial could end before it" in err, err
