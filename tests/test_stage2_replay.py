"""Replay buffer: ring order, float32 columns, seeded sampling, exact resume, clear errors."""
import numpy as np
import pytest

from skill_critic_ros.core.replay import Field, ReplayBuffer, ReplayError

FIELDS = {"obs": Field((3,)), "k": Field((), np.int64), "reward": Field(())}


def _row(i):
    return {"obs": np.full(3, i, np.float64), "k": i % 4, "reward": float(i)}


def test_ring_buffer_overwrites_the_oldest_rows_and_stores_float32():
    buf = ReplayBuffer(FIELDS, capacity=5)
    for i in range(8):
        buf.add(_row(i))
    assert len(buf) == 5 and buf.total_added == 8
    assert sorted(buf.column("reward").tolist()) == [3, 4, 5, 6, 7]
    assert buf.column("obs").dtype == np.float32 and buf.column("k").dtype == np.int64
    batch = buf.sample(64)
    assert set(batch["reward"].tolist()) <= {3.0, 4.0, 5.0, 6.0, 7.0}
    assert (batch["obs"][:, 0] == batch["reward"]).all()  # rows stay aligned across columns


def test_add_batch_keeps_only_the_newest_rows_beyond_capacity():
    buf = ReplayBuffer(FIELDS, capacity=4)
    buf.add(_row(0))
    rows = {"obs": np.arange(18, dtype=np.float32).reshape(6, 3), "k": np.arange(6), "reward": np.arange(6.0) + 10}
    buf.add_batch(rows)
    assert len(buf) == 4 and sorted(buf.column("reward").tolist()) == [12, 13, 14, 15]
    buf.add(_row(99))
    assert sorted(buf.column("reward").tolist()) == [13, 14, 15, 99]


def test_sampling_is_seeded_and_resumes_exactly():
    a, b = ReplayBuffer(FIELDS, 50, seed=3), ReplayBuffer(FIELDS, 50, seed=3)
    for i in range(30):
        a.add(_row(i))
        b.add(_row(i))
    assert a.sample(16)["reward"].tolist() == b.sample(16)["reward"].tolist()
    a.sample(8)
    c = ReplayBuffer(FIELDS, 50, seed=123)
    c.load_state_dict(a.state_dict())
    for _ in range(3):
        assert a.sample(16)["reward"].tolist() == c.sample(16)["reward"].tolist()
    a.add(_row(77))
    c.add(_row(77))
    assert a.sample(32)["reward"].tolist() == c.sample(32)["reward"].tolist()


def test_state_without_contents_keeps_rng_but_empties_rows():
    a = ReplayBuffer(FIELDS, 10, seed=1)
    a.add(_row(1))
    state = a.state_dict(include_contents=False)
    assert "data" not in state
    b = ReplayBuffer(FIELDS, 10)
    b.load_state_dict(state)
    assert len(b) == 0 and b.total_added == 1


def test_clear_errors():
    buf = ReplayBuffer(FIELDS, 10)
    with pytest.raises(ReplayError, match="empty"):
        buf.sample(4)
    with pytest.raises(ReplayError, match="missing \\['reward'\\]"):
        buf.add({"obs": np.zeros(3), "k": 0})
    with pytest.raises(ReplayError, match="'obs'.*shape"):
        buf.add({"obs": np.zeros(4), "k": 0, "reward": 0.0})
    assert len(buf) == 0  # nothing half-written
    with pytest.raises(ReplayError, match="does not fit"):
        ReplayBuffer(FIELDS, 11).load_state_dict(buf.state_dict())
    with pytest.raises(ReplayError, match="capacity"):
        ReplayBuffer(FIELDS, 0)
