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
