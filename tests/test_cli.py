"""The ``ssrl`` command line: evaluation output shapes, refusals with one clear line."""

from __future__ import annotations

import json

from ssrl_core.cli import main, row_labels
from ssrl_core.config import LearnConfig
from ssrl_core.continual import ContinualLearner
from tests.learner.synthetic import write_task_folder


def test_evaluate_prints_a_table_or_json_keyed_by_task_name(tmp_path, capsys):
    bags = write_task_folder(tmp_path / "bags", episodes=2, length=30)
    ContinualLearner(bags, tmp_path / "run", LearnConfig.for_scale("smoke", method="finetune", steps=30), progress=False).run()
    ck = str(tmp_path / "run" / "checkpoints" / "latest.pt")
    assert main(["evaluate", "--checkpoint", ck, "--episodes", "2", "--max-episode-steps", "20"]) == 0
    table = capsys.readouterr().out
    assert "| head | episodes | mean | min | max |" in table and "| cheetah-vel-1 | 2 |" in table
    assert main(["evaluate", "--checkpoint", ck, "--episodes", "2", "--max-episode-steps", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert sorted(out) == ["cheetah-vel-0", "cheetah-vel-1"] and len(out["cheetah-vel-0"]["returns"]) == 2
    assert main(["evaluate", "--checkpoint", ck, "--episodes", "0"]) == 2
    assert "--episodes must be >= 1" in capsys.readouterr().err


def test_bad_settings_and_folders_get_one_line(tmp_path, capsys):
    bags = write_task_folder(tmp_path / "bags", n_tasks=1, episodes=1, length=10)
    assert main(["learn", "--bags", str(bags), "--scale", "smoke", "--lambda-r", "nan", "--out", str(tmp_path / "r")]) == 2
    assert "lambda_r must be a finite number" in capsys.readouterr().err
    (bags / "task-abc.mcap").write_bytes(b"")
    assert main(["learn", "--bags", str(bags), "--scale", "smoke", "--out", str(tmp_path / "r")]) == 2
    assert "task-abc.mcap" in capsys.readouterr().err
    assert main(["learn", "--bags", str(tmp_path / "nowhere"), "--scale", "smoke"]) == 2
    assert "no such data folder" in capsys.readouterr().err


def test_table_rows_must_exist(tmp_path, capsys):
    bags = write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=1, episodes=1, length=10)
    assert main(["table", "--table", "ablations", "--bags", str(bags), "--scale", "smoke", "--rows", "SS-RL,Nope"]) == 2
    assert "unknown rows ['Nope']" in capsys.readouterr().err


def test_row_labels_keep_their_own_comma(tmp_path, capsys):
    assert row_labels("SS-RL,Finetune") == ["SS-RL", "Finetune"]
    assert row_labels("SS-RL, buffer 200|SS-RL, buffer 300") == ["SS-RL, buffer 200", "SS-RL, buffer 300"]
    assert row_labels("SS-RL, buffer 50,Finetune") == ["SS-RL, buffer 50", "Finetune"]
    bags = write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=1, episodes=1, length=10)
    assert main(["table", "--table", "buffer", "--bags", str(bags), "--scale", "smoke", "--existing",
                 "--results", str(tmp_path / "none"), "--rows", "SS-RL, buffer 200"]) == 2
    assert "no result file of these trials" in capsys.readouterr().err  # the label was known


def test_teacher_alpha_reaches_every_trial_and_keeps_the_scale_teacher(tmp_path, monkeypatch, capsys):
    import ssrl_core.tables

    seen = []
    monkeypatch.setattr(ssrl_core.tables, "existing_results", lambda trials, _d: (seen.extend(trials), ([], []))[1])
    bags = write_task_folder(tmp_path / "cheetah-vel" / "mr", n_tasks=1, episodes=1, length=10)
    base = ["table", "--table", "methods", "--bags", str(bags), "--scale", "smoke", "--existing", "--rows", "SS-RL"]
    assert main(base) == 2 and main(base + ["--teacher-alpha", "0", "--teacher-steps", "77"]) == 2
    default, bc = seen
    assert default.config["teacher"]["alpha"] == 2.5 and bc.config["teacher"]["alpha"] == 0.0
    assert (default.config["teacher_steps"], bc.config["teacher_steps"]) == (120, 77)
    assert bc.config["teacher"]["hidden"] == default.config["teacher"]["hidden"] == [64, 64]
    assert bc.key != default.key, "other teachers, other trials"


def test_every_help_shows_the_true_defaults(capsys):
    import pytest

    from ssrl_core.config import CollectConfig

    for command in ("collect", "learn", "table", "evaluate", "inspect"):
        with pytest.raises(SystemExit) as done:
            main([command, "--help"])
        assert done.value.code == 0, command
        text = " ".join(capsys.readouterr().out.split())
        if command == "collect":
            bench = CollectConfig.for_scale("bench", "ant-dir")
            assert f"ant-dir {bench.sac_steps}" in text and f"bench {bench.mr_floor}" in text and "10 % of" in text
        if command == "learn":
            bench, paper = LearnConfig.for_scale("bench"), LearnConfig.for_scale("paper")
            assert f"(default: bench {bench.steps} (smoke 120, paper {paper.steps}))" in text


def test_boolean_settings_parse_true_and_false(capsys):
    from ssrl_core.flags import parse_bool as _bool

    assert _bool("false") is False and _bool("True") is True
    import pytest

    with pytest.raises(SystemExit):
        main(["collect", "--float32", "maybe", "--out", "/nonexistent"])
    assert "expected true or false" in capsys.readouterr().err


def test_foreign_files_and_bad_metadata_get_one_line_naming_them(tmp_path, capsys):
    import json as _json

    import numpy as np

    from ssrl_core.bag import BagWriter
    from ssrl_core.data import Transition
    from ssrl_core.tasks import TaskSequence, sample_sequence

    (tmp_path / "text.mcap").write_text("hello\nworld\n")
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "binary.mcap").write_bytes(bytes(range(200, 256)) * 4)
    assert main(["inspect", str(tmp_path / "text.mcap"), str(tmp_path / "empty.mcap"), str(tmp_path / "binary.mcap")]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err == [f"error: {tmp_path / 'text.mcap'}: not an MCAP file but text, starting 'hello'",
                   f"error: {tmp_path / 'empty.mcap'}: empty file",
                   f"error: {tmp_path / 'binary.mcap'}: not an MCAP file (it does not start with the MCAP magic)"]
    (tmp_path / "README.md").write_text("# not a checkpoint\n")
    assert main(["evaluate", "--checkpoint", str(tmp_path / "README.md")]) == 2
    assert capsys.readouterr().err.strip() == f"ssrl evaluate: error: {tmp_path / 'README.md'} is not a torch checkpoint (no zip archive)"

    # A cheetah-vel sequence over ant-sized (27/8) data is refused before any training.
    folder = tmp_path / "ant-as-cheetah"
    seq = sample_sequence("cheetah-vel", 0, 2)
    rng = np.random.default_rng(0)
    for task in range(2):
        w = BagWriter(folder / f"task-{task}.mcap", {"family": "cheetah-vel", "sequence": seq.to_json()})
        dim = 17 if task == 0 else 27
        for step in range(10):
            w.write_transition(Transition(rng.normal(size=dim), rng.uniform(-1, 1, 6 if task == 0 else 8), 0.0,
                                          rng.normal(size=dim), False, step == 9, task, 0, step), step)
        w.close()
    assert main(["learn", "--bags", str(folder), "--scale", "smoke", "--out", str(tmp_path / "r")]) == 2
    line = capsys.readouterr().err.strip()
    assert "task-1.mcap holds 27/8-dim" in line and "cheetah-vel, which has 17/6" in line and "\n" not in line
    assert not (tmp_path / "r" / "checkpoints").exists()

    # Sequence files: missing, not JSON, a JSON list.
    (tmp_path / "bad.json").write_text("{\n")
    (tmp_path / "list.json").write_text(_json.dumps([1, 2]))
    for name, words in (("missing.json", "cannot read"), ("bad.json", "not valid JSON"), ("list.json", "not a task sequence")):
        try:
            TaskSequence.load(tmp_path / name)
        except ValueError as exc:
            assert str(exc).startswith(f"{tmp_path / name}: {words}"), exc
        else:
            raise AssertionError(f"{name} was accepted")


def test_nested_settings_have_flags_that_reach_the_run(tmp_path):
    import argparse

    from ssrl_core.config import LearnConfig as Config
    from ssrl_core.flags import add_config_args, apply, overrides

    parser = argparse.ArgumentParser()
    add_config_args(parser, Config)
    args = parser.parse_args(["--mbts.dynamics.members", "4", "--teacher.alpha", "1.5", "--policy-hidden", "32,16",
                              "--steps", "7"])
    cfg = apply(Config.for_scale("smoke"), overrides(args, Config)).validate()
    assert (cfg.mbts.dynamics.members, cfg.teacher.alpha, cfg.policy_hidden, cfg.steps) == (4, 1.5, (32, 16), 7)
    assert cfg.mbts.dynamics.elites == Config.for_scale("smoke").mbts.dynamics.elites, "the rest keeps the scale's values"
    bags = write_task_folder(tmp_path / "bags", n_tasks=1, episodes=1, length=20)
    assert main(["learn", "--bags", str(bags), "--scale", "smoke", "--method", "finetune", "--steps", "5",
                 "--teacher.hidden", "8,8", "--out", str(tmp_path / "run")]) == 0
    saved = json.loads((tmp_path / "run" / "config.json").read_text())["config"]
    assert saved["teacher"]["hidden"] == [8, 8] and saved["steps"] == 5
