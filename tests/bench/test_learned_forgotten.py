"""benchmarks/learned_forgotten.py: PER = A − F (Eq. 14), which result files it reads, and its test against SS-RL."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from ssrl_core.metrics import per_bwt
from ssrl_core.tables import resolved

_spec = importlib.util.spec_from_file_location(
    "learned_forgotten", Path(__file__).resolve().parents[2] / "benchmarks" / "learned_forgotten.py")
lf = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = lf  # its dataclass looks its module up there
_spec.loader.exec_module(lf)

MATRIX = [[-10.0, None, None], [-30.0, 5.0, None], [-40.0, 2.0, 7.0]]


def test_split_is_learned_minus_forgotten_and_forgotten_is_bwt_over_n():
    per, learned, forgot = lf.split(MATRIX)
    assert learned == pytest.approx((-10.0 + 5.0 + 7.0) / 3)
    assert forgot == pytest.approx(((-10.0 + 40.0) + (5.0 - 2.0)) / 3)
    eq14_per, bwt = per_bwt(MATRIX)
    assert per == eq14_per and per == pytest.approx(learned - forgot)
    assert forgot == pytest.approx(bwt * 2 / 3)


def test_a_matrix_of_one_evaluation_learned_its_per_and_forgot_nothing_measured():
    per, learned, forgot = lf.split([[None, None], [3.0, 5.0]])  # Multitask: only the last row
    assert per == learned == 4.0 and forgot is None


def _result(folder: Path, key: str, label: str, seed: int, matrix, bags="cheetah-vel/m", teacher_steps=30000,
            teachers=(-20.0, 0.0, 20.0)) -> None:
    cfg = {"seed": seed, "eval_episodes": 5, "max_episode_steps": 1000, "teacher": {"alpha": 2.5},
           "teacher_steps": teacher_steps, "steps": 10000, "schedule": "sequential"}
    per, bwt = per_bwt(matrix)
    info = {f"t{i}": {"key": f"{seed}-{i}", "return": r} for i, r in enumerate(teachers)}
    (folder / f"{key}.json").write_text(json.dumps({"label": label, "bags": bags, "config": cfg, "matrix": matrix,
                                                    "PER": per, "BWT": bwt, "teachers": info}))


def _shifted(d: float):
    return [[v + d if v is not None else None for v in row] for row in MATRIX]


def test_rows_keep_their_bags_and_seeds_and_test_each_row_against_ss_rl(tmp_path):
    for s in range(3):
        _result(tmp_path, f"{s:016x}", "SS-RL", s, _shifted(s))
        _result(tmp_path, f"{s + 16:016x}", "EWC", s, [[-10.0 + s, None, None], [-10.0, 5.0, None], [-10.0, 5.0, 7.0]])
    _result(tmp_path, f"{99:016x}", "SS-RL", 0, _shifted(100.0), bags="cheetah-vel/mr")
    _result(tmp_path, f"{98:016x}", "SS-RL", 7, _shifted(100.0))
    (tmp_path / "head-episodes-all.json").write_text("[]")  # a report beside the trials, not a trial
    found = lf.rows_of(tmp_path, "cheetah-vel/m", seeds={0, 1, 2})
    assert set(found.rows) == {"SS-RL", "EWC"} and found.seeds() == [0, 1, 2] and found.settings == (5, 1000)
    assert found.ceiling == [0.0, 0.0, 0.0]  # one per distinct teacher set (here: per seed)
    ss, ewc = found.rows["SS-RL"], found.rows["EWC"]
    assert ss["A"] == pytest.approx([2 / 3 + s for s in range(3)])
    assert ss["A-T"] == pytest.approx(ss["A"])  # the teachers' mean is 0
    assert ewc["F"] == pytest.approx([s / 3 for s in range(3)])  # head 0 lost s, head 1 nothing
    md = lf.report(found, "cheetah-vel/m", "SS-RL", {"zero action": [-50.0, -50.0, -50.0]}, str(tmp_path))
    line = [ln for ln in md.splitlines() if ln.startswith("| EWC |")][0]
    ta = resolved(ewc["A"], ss["A"])
    tf = resolved(ewc["F"], ss["F"])
    assert line.endswith(f"| {'**' if abs(ta) > 2 else ''}{ta:+.2f}{'**' if abs(ta) > 2 else ''} | **{tf:+.2f}** |")
    assert "| *zero action* | 3 | -50.0 ± 0.0 | -50.0 ± 0.0 | | | | |" in md.splitlines()
    assert "| *teachers μ_i on their own tasks (ceiling)* | 3 | 0.0 ± 0.0 |" in md


def test_a_row_of_fewer_than_three_seeds_is_not_tested(tmp_path):
    for s in range(3):
        _result(tmp_path, f"{s:016x}", "SS-RL", s, _shifted(s))
    _result(tmp_path, f"{20:016x}", "DGR", 0, _shifted(50.0))
    md = lf.report(lf.rows_of(tmp_path, "cheetah-vel/m"), "cheetah-vel/m", "SS-RL", {}, "x")
    assert [ln for ln in md.splitlines() if ln.startswith("| DGR |")][0].endswith("| – | – |")


def test_trials_of_two_protocols_are_not_mixed(tmp_path):
    _result(tmp_path, f"{1:016x}", "SS-RL", 0, MATRIX)
    _result(tmp_path, f"{2:016x}", "SS-RL", 1, MATRIX, teacher_steps=10000)
    with pytest.raises(ValueError, match="do not share one protocol"):
        lf.rows_of(tmp_path, "cheetah-vel/m")
    assert lf.rows_of(tmp_path, "cheetah-vel/m", seeds={0}).rows["SS-RL"]["seed"] == [0]


def test_a_broken_result_file_is_named_in_one_line_and_nothing_is_written(tmp_path):
    _result(tmp_path, f"{1:016x}", "SS-RL", 0, MATRIX)
    (tmp_path / f"{2:016x}.json").write_text('{"label": "SS-RL", "bags": "cheetah-vel/m", "config": {"seed"')
    with pytest.raises(SystemExit) as e:
        lf.main(["--results", str(tmp_path), "--bags", "cheetah-vel/m", "--out", str(tmp_path / "out")])
    assert str(e.value).startswith(f"{tmp_path / (f'{2:016x}' + '.json')}: not a readable trial result file")
    assert "\n" not in str(e.value) and not (tmp_path / "out").exists()
