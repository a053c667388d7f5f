"""MCAP datasets: exact round trip, an independent reader, and clear errors on bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from ssrl_core.bag import (
    BagError,
    BagWriter,
    encode_float64_multiarray,
    is_complete,
    iter_transitions,
    read_info,
    read_transitions,
)
from ssrl_core.data import Transition, layout_sizes, pack_transition


def _transitions(n_episodes=3, length=120, obs_dim=17, act_dim=6, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for ep in range(n_episodes):
        obs = rng.normal(size=obs_dim)
        for step in range(length):
            nxt = rng.normal(size=obs_dim)
            out.append(Transition(obs, rng.uniform(-1, 1, act_dim), float(rng.normal()), nxt, False, step == length - 1, 2, ep, step))
            obs = nxt
    return out


def _write(path: Path, items, **meta) -> Path:
    w = BagWriter(path, {"family": "cheetah-vel", **meta}, chunk_size=4096)
    for i, t in enumerate(items):
        w.write_transition(t, i * 50_000_000)
    return w.close({"note": "test"})


def test_round_trip_is_exact_and_metadata_kept(tmp_path):
    items = _transitions()
    path = _write(tmp_path / "d.mcap", items, quality="mr")
    read = list(iter_transitions(path))
    assert len(read) == len(items)
    for a, b in zip(items, read):
        assert np.array_equal(a.obs, b.obs) and np.array_equal(a.action, b.action) and np.array_equal(a.next_obs, b.next_obs)
        assert (a.reward, a.terminated, a.truncated, a.task, a.episode, a.step) == (
            b.reward, b.terminated, b.truncated, b.task, b.episode, b.step)
    arrays, info = read_transitions(path)
    assert arrays.obs.shape == (360, 17) and info.dataset["quality"] == "mr" and info.summary["n_transitions"] == "360"
    assert np.allclose(arrays.episode_returns(), [sum(t.reward for t in items if t.episode == e) for e in range(3)])
    assert not (tmp_path / "d.mcap.part").exists()


def test_rosbags_reads_the_file_independently(tmp_path):
    items = _transitions(1, 50)
    path = _write(tmp_path / "d.mcap", items)
    with AnyReader([path]) as reader:
        assert [c.topic for c in reader.connections] == ["/transition"]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert len(msgs) == 50
    assert [(d.label, d.size) for d in msgs[0].layout.dim] == layout_sizes(17, 6)
    assert np.array_equal(msgs[7].data, pack_transition(items[7]))


def test_cdr_encoding_decodes_in_rclpy():
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64MultiArray

    from ssrl_ros.messages import transition_from_msg, transition_msg

    t = _transitions(1, 1)[0]
    msg = deserialize_message(encode_float64_multiarray(layout_sizes(17, 6), pack_transition(t)), Float64MultiArray)
    assert msg == transition_msg(t)
    assert np.array_equal(transition_from_msg(msg).next_obs, t.next_obs)


def test_truncated_file_names_file_and_keeps_recovered(tmp_path):
    path = _write(tmp_path / "d.mcap", _transitions())
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.raises(BagError, match="cut.mcap: truncated") as err:
        list(iter_transitions(cut))
    assert 0 < len(err.value.recovered) < 360
    assert "recovered" in str(err.value)
    assert not is_complete(cut) and is_complete(path)


def test_file_cut_at_chunk_boundary_is_not_silently_short(tmp_path):
    """Even when every chunk that is there is whole, the missing summary is reported."""
    path = _write(tmp_path / "d.mcap", _transitions())
    data = path.read_bytes()
    # Find a cut where the chunk records parse but the footer and summary are gone.
    for frac in np.linspace(0.3, 0.95, 40):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        with pytest.raises(BagError, match="cut.mcap: truncated") as err:
            list(iter_transitions(cut))
        assert len(err.value.recovered) <= 360


def test_corrupt_bytes_fail_crc(tmp_path):
    path = _write(tmp_path / "d.mcap", _transitions())
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(BagError, match="bad.mcap: corrupt"):
        list(iter_transitions(bad))


def test_missing_transition_and_bad_values_are_errors(tmp_path):
    items = _transitions(1, 20)
    path = _write(tmp_path / "gap.mcap", items[:10] + items[11:])
    with pytest.raises(BagError, match="jumps from step 9 to 11") as err:
        list(iter_transitions(path))
    assert len(err.value.recovered) == 10
    nan = Transition(items[0].obs, np.full(6, np.nan), 0.0, items[0].next_obs, False, False, 0, 0, 0)
    with pytest.raises(BagError, match="NaN"):
        list(iter_transitions(_write(tmp_path / "nan.mcap", [nan])))
    wide = Transition(np.zeros(27), np.zeros(8), 0.0, np.zeros(27), False, False, 0, 0, 1)
    with pytest.raises(BagError, match="sizes"):
        list(iter_transitions(_write(tmp_path / "dims.mcap", items[:1] + [wide])))
    with pytest.raises(BagError, match="no such file"):
        list(iter_transitions(tmp_path / "absent.mcap"))
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagError, match="junk.mcap"):
        list(iter_transitions(tmp_path / "junk.mcap"))


def test_unfinished_writer_leaves_no_dataset(tmp_path):
    w = BagWriter(tmp_path / "x.mcap", {})
    w.write_transition(_transitions(1, 1)[0], 0)
    w.abort()
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "x.mcap.part").exists()
    assert read_info(_write(tmp_path / "y.mcap", _transitions(1, 2), quality="m")).dataset["quality"] == "m"


def test_every_corruption_is_a_bag_error_naming_the_file(tmp_path):
    """Seeded byte corruptions and cuts of a real file: the reader succeeds or raises BagError, nothing else."""
    from tests.learner.synthetic import write_task_folder
    from ssrl_core.bag import BagError, read_info

    good = write_task_folder(tmp_path / "bags", n_tasks=1, episodes=4, length=50) / "task-0.mcap"
    data = good.read_bytes()
    rng = np.random.default_rng(0)
    outcomes = {"read": 0, "BagError": 0}
    for k in range(300):
        damaged = bytearray(data)
        if k % 5 == 4:
            damaged = damaged[: int(rng.integers(0, len(data)))]
        else:
            for _ in range(int(rng.integers(1, 9))):
                damaged[int(rng.integers(len(damaged)))] = int(rng.integers(256))
        path = tmp_path / f"damaged-{k}.mcap"
        path.write_bytes(bytes(damaged))
        for read in (lambda p: list(iter_transitions(p)), read_info):
            try:
                read(path)
                outcomes["read"] += 1
            except BagError as exc:
                assert str(path) in str(exc)
                outcomes["BagError"] += 1
        path.unlink()
    assert outcomes["BagError"] > 100, outcomes


def test_a_recording_is_never_replaced_and_one_writer_holds_a_path(tmp_path):
    first = _write(tmp_path / "r.mcap", _transitions(1, 30))
    with pytest.raises(ValueError, match="already exists"):
        BagWriter(first, {})
    assert len(list(iter_transitions(first))) == 30, "the refused writer must not touch the first recording"
    a = BagWriter(tmp_path / "s.mcap", {})
    with pytest.raises(ValueError, match="another writer is recording"):
        BagWriter(tmp_path / "s.mcap", {})
    b = BagWriter(tmp_path / "t.mcap", {})
    assert a.part != b.part and a.part.name.startswith("s.mcap.") and a.part.suffix == ".part"
    a.write_transition(_transitions(1, 1)[0], 0)
    (tmp_path / "s.mcap").write_bytes(b"someone else's file")
    with pytest.raises(ValueError, match="appeared while recording; the recording is kept as"):
        a.close()
    assert (tmp_path / "s.mcap").read_bytes() == b"someone else's file" and is_complete(a.part)
    b.abort()
    assert not list(tmp_path.glob("*.lock")) and not (tmp_path / "t.mcap").exists()
    replaced = BagWriter(first, {}, overwrite=True)
    replaced.write_transition(_transitions(1, 1)[0], 0)
    assert len(list(iter_transitions(replaced.close()))) == 1


_FILL_UNTIL_FULL = """
import resource, sys
sys.path.insert(0, {repo!r})
from ssrl_core.bag import BagWriter
from tests.test_bag import _transitions
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))  # writes past it fail with EFBIG, like a full disk
w = BagWriter({path!r}, {{"family": "cheetah-vel"}}, chunk_size=1 << 20)
items = _transitions(40, 50)
try:
    for i, t in enumerate(items):
        w.write_transition(t, i)
        if i % 20 == 19:
            w.flush()
except OSError as exc:
    print("write failed:", exc.strerror, "after", i)
    w.salvage({{"quality": "mr"}})
    sys.exit(3)
"""


def test_a_write_error_keeps_every_complete_chunk_readable(tmp_path):
    import subprocess
    import sys

    from ssrl_core.repair import scan

    repo = str(Path(__file__).resolve().parents[1])
    path = tmp_path / "full.mcap"
    proc = subprocess.run([sys.executable, "-c", _FILL_UNTIL_FULL.format(repo=repo, limit=60_000, path=str(path))],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3 and "write failed: File too large" in proc.stdout, proc.stdout + proc.stderr
    kept = list(iter_transitions(path))  # the closing summary matches what was kept
    assert 100 <= len(kept) < 2000 and len(kept) % 20 == 0, "whole flushed chunks are kept, the cut-off one is not"
    want = _transitions(40, 50)
    assert all(np.array_equal(a.obs, b.obs) and a.step == b.step for a, b in zip(kept, want))
    info = read_info(path)
    assert info.dataset["quality"] == "mr" and "write error" in info.summary["repaired"]
    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == len(kept)
    assert not list(tmp_path.glob("*.part")) and scan(path).finished


def test_closing_records_that_do_not_fit_give_up_the_last_chunk_not_the_file(tmp_path):
    """The disk is still full when the recording is finished: the last whole chunk makes room for the footer."""
    import shutil
    import subprocess
    import sys

    from ssrl_core.repair import scan

    w = BagWriter(tmp_path / "rec.mcap", {"family": "cheetah-vel"}, chunk_size=1 << 20)
    for i, t in enumerate(_transitions(5, 40)):
        w.write_transition(t, i)
        if i % 40 == 39:
            w.flush()  # five whole chunks of 40 transitions
    part = tmp_path / "cut.mcap.part"
    shutil.copyfile(w._tmp, part)
    w.abort()
    size = part.stat().st_size
    assert scan(part).good_bytes == size and len(scan(part).chunk_starts) == 5
    script = (f"import resource, sys; sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})\n"
              f"resource.setrlimit(resource.RLIMIT_FSIZE, ({size + 16}, {size + 16}))\n"
              f"from ssrl_core.repair import finish_in_place\nfinish_in_place({str(part)!r}, {{'quality': 'mr'}})\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    kept = list(iter_transitions(part))
    assert len(kept) == 160, "the last of five chunks went, the other four stay readable"
    assert scan(part).finished and read_info(part).dataset["quality"] == "mr"


def test_repair_turns_a_cut_or_unfinished_file_into_its_complete_chunks(tmp_path, capsys):
    from ssrl_core.cli import main

    items = _transitions()
    data = _write(tmp_path / "whole.mcap", items).read_bytes()
    rng = np.random.default_rng(5)
    for k, cut in enumerate(sorted(rng.integers(200, len(data), 12).tolist()) + [len(data) - 1]):
        cut_file = tmp_path / f"cut{k}.mcap"
        cut_file.write_bytes(data[:cut])
        with pytest.raises(BagError, match="truncated"):
            list(iter_transitions(cut_file))
        assert main(["repair", str(cut_file)]) == 0
        assert "kept" in capsys.readouterr().out
        repaired = list(iter_transitions(tmp_path / f"cut{k}.repaired.mcap"))
        assert repaired == [] or all(np.array_equal(a.next_obs, b.next_obs) for a, b in zip(repaired, items))
        assert cut_file.read_bytes() == data[:cut], "the original is kept"
    assert len(repaired) == len(items), "a cut footer loses no transition"
    part = tmp_path / "live.mcap.1234-abcdef.part"
    part.write_bytes(data[: len(data) // 2])
    assert main(["repair", str(part)]) == 0 and len(list(iter_transitions(tmp_path / "live.mcap"))) > 0
    assert main(["repair", str(part)]) == 2 and "already exists" in capsys.readouterr().err
    assert main(["repair", str(tmp_path / "whole.mcap")]) == 2 and "already a finished file" in capsys.readouterr().err


def test_a_recording_across_a_sim_restart_keeps_every_transition(tmp_path):
    from dataclasses import replace

    run1 = _transitions(2, 30, seed=1)  # episodes 0, 1
    cut = [t for t in _transitions(3, 30, seed=2) if not (t.episode == 2 and t.step >= 12)]  # 0, 1, then 2 cut at step 12
    run3 = [replace(t, episode=0) for t in _transitions(1, 20, seed=3)]  # restarted again during its first episode
    read = list(iter_transitions(_write(tmp_path / "r.mcap", run1 + cut + run3)))
    assert len(read) == len(run1) + len(cut) + len(run3)
    assert [r.episode for r in read[::10]] == [0] * 3 + [1] * 3 + [2] * 3 + [3] * 3 + [4, 4] + [5, 5], "unique episode ids"
    assert all(np.array_equal(a.obs, b.obs) for a, b in zip(read, run1 + cut + run3))
    arrays, _ = read_transitions(tmp_path / "r.mcap")
    assert len(np.unique(arrays.episode)) == 6
    resumed = run1 + [replace(t, step=t.step + 5) for t in _transitions(1, 5, seed=4)]
    with pytest.raises(BagError, match="episode 0 resumes at step 5"):
        list(iter_transitions(_write(tmp_path / "bad.mcap", resumed)))


def test_folder_family_reads_task_0_and_names_the_folder_when_it_cannot(tmp_path):
    from ssrl_core.bag import folder_family
    from tests.learner.synthetic import write_task_folder

    assert folder_family(write_task_folder(tmp_path / "ant", n_tasks=1, episodes=1, length=3, family="ant-dir")) == "ant-dir"
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="empty: no task-0.mcap"):
        folder_family(tmp_path / "empty")
