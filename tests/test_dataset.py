"""Demonstration HDF5 format: round trip, fingerprint, validation, float32, atomic writes."""
import h5py
import numpy as np
import pytest

from sim_bridge.dataset import FORMAT, DatasetFormatError, load_dataset, write_dataset
from sim_bridge.maze.env import AGENT_CENTRIC, OBS_LABELS

META = {"env_name": "random_maze", "env_version": "pointmaze-1", "obs_labels": list(OBS_LABELS),
        "agent_centric": list(AGENT_CENTRIC), "act_dim": 2, "planner": "test planner", "seed": 5,
        "maze": {"min_size": 7, "max_size": 12}}


def make_episodes(n=3, seed=0):
    rng = np.random.default_rng(seed)
    eps = []
    for i in range(n):
        t = int(rng.integers(5, 30))
        term = np.zeros(t, bool)
        term[-1] = i % 2 == 0
        eps.append({"observations": rng.normal(size=(t, 20)),  # float64 in: stored as float32
                    "actions": rng.uniform(-1, 1, (t, 2)), "rewards": (rng.random(t) > 0.5).astype(float),
                    "terminals": term, "timeouts": ~term & (np.arange(t) == t - 1),
                    "layout_seed": 100 + i, "success": i % 2 == 0})
    return eps


def test_round_trip(tmp_path):
    eps = make_episodes()
    path = write_dataset(tmp_path / "d.h5", eps, META)
    ds = load_dataset(path)
    assert ds.num_episodes == 3 and ds.num_steps == sum(len(e["actions"]) for e in eps)
    assert ds.observations.dtype == np.float32 and ds.actions.dtype == np.float32
    assert ds.rewards.dtype == np.float32 and ds.terminals.dtype == np.bool_
    assert ds.episode_starts.dtype == np.int64 and ds.layout_seeds.dtype == np.int64
    for i, ep in enumerate(eps):
        got = ds.episode(i)
        np.testing.assert_array_equal(got["observations"], ep["observations"].astype(np.float32))
        np.testing.assert_array_equal(got["actions"], ep["actions"].astype(np.float32))
        np.testing.assert_array_equal(got["terminals"], ep["terminals"])
        np.testing.assert_array_equal(got["timeouts"], ep["timeouts"])
        assert got["layout_seed"] == 100 + i and got["success"] == (i % 2 == 0)
    assert list(ds.episode_lengths) == [len(e["actions"]) for e in eps]
    assert ds.meta["format"] == FORMAT and ds.meta["obs_labels"] == list(OBS_LABELS)
    assert ds.meta["agent_centric"] == list(AGENT_CENTRIC) and ds.meta["maze"]["max_size"] == 12
    assert ds.meta["seed"] == 5 and ds.meta["act_dim"] == 2 and "created" in ds.meta
    with h5py.File(path) as f:  # the raw file has the documented layout
        assert f["observations"].dtype == np.float32 and f["observations"].shape == (ds.num_steps, 20)
        assert f.attrs["obs_labels"].startswith("[")
    with pytest.raises(IndexError):
        ds.episode(3)


def test_fingerprint_stable_and_sensitive(tmp_path):
    eps = make_episodes()
    a = load_dataset(write_dataset(tmp_path / "a.h5", eps, META)).fingerprint()
    b = load_dataset(write_dataset(tmp_path / "b.h5", eps, {**META, "created": "other", "planner": "x"}))
    assert a == b.fingerprint() and len(a) == 64
    eps[1]["actions"][2, 0] += 1e-3
    assert load_dataset(write_dataset(tmp_path / "c.h5", eps, META)).fingerprint() != a
    eps = make_episodes()
    eps[2]["layout_seed"] = 7
    assert load_dataset(write_dataset(tmp_path / "d.h5", eps, META)).fingerprint() != a
    labels = list(OBS_LABELS)
    labels[0] = "x"
    assert load_dataset(write_dataset(tmp_path / "e.h5", make_episodes(), {**META, "obs_labels": labels})
                        ).fingerprint() != a


def test_wrong_format_refused(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f.attrs["format"] = "d4rl"
        f["observations"] = np.zeros((3, 20), np.float32)
    with pytest.raises(DatasetFormatError, match="format attribute is 'd4rl'"):
        load_dataset(p)
    txt = tmp_path / "x.h5"
    txt.write_text("not hdf5")
    with pytest.raises(DatasetFormatError, match="not an HDF5 file"):
        load_dataset(txt)
    with pytest.raises(FileNotFoundError):
        load_dataset(tmp_path / "missing.h5")


@pytest.mark.parametrize("damage, words", [
    (lambda f: f.__delitem__("rewards"), "missing dataset 'rewards'"),
    (lambda f: (f.__delitem__("actions"), f.create_dataset("actions", data=np.zeros((1, 2)))), "dtype float64"),
    (lambda f: (f.__delitem__("episode_lengths"), f.create_dataset("episode_lengths", data=np.array([1, 1, 1]))),
     "do not tile"),
    (lambda f: f.attrs.__delitem__("planner"), "missing file attributes"),
])
def test_inconsistent_files_refused(tmp_path, damage, words):
    p = write_dataset(tmp_path / "d.h5", make_episodes(), META)
    with h5py.File(p, "a") as f:
        damage(f)
    with pytest.raises(DatasetFormatError, match=words):
        load_dataset(p)


def test_write_is_atomic_and_validates_input(tmp_path):
    p = tmp_path / "d.h5"
    write_dataset(p, make_episodes(2), META)
    before = load_dataset(p).fingerprint()
    bad = make_episodes(2)
    bad[1]["actions"] = np.zeros((3, 2))  # wrong length
    with pytest.raises(ValueError, match="shapes"):
        write_dataset(p, bad, META)
    assert load_dataset(p).fingerprint() == before  # the old file is intact
    assert [q.name for q in tmp_path.iterdir()] == ["d.h5"]  # no temporary file left behind
    with pytest.raises(ValueError, match="meta lacks"):
        write_dataset(tmp_path / "e.h5", make_episodes(1), {"env_name": "x"})
