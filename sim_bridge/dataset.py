"""Demonstration dataset: one HDF5 file of flat D4RL/Minari-style arrays (format in docs/ARCHITECTURE.md).

File attributes: ``format`` (= FORMAT), ``env_name``, ``env_version``, ``obs_labels`` (JSON list),
``agent_centric`` (JSON list), ``act_dim``, ``planner``, ``seed``, ``created`` (ISO time), plus any extra
metadata (JSON-encoded when not a plain scalar). Datasets, N steps and E episodes:

    observations (N, D) float32   actions (N, A) float32   rewards (N,) float32
    terminals (N,) bool           timeouts (N,) bool
    episode_starts (E,) int64     episode_lengths (E,) int64
    layout_seeds (E,) int64       success (E,) bool

Files are written atomically (a temporary file in the same directory, then ``os.replace``), so a reader
never sees a half-written dataset and an interrupted run leaves the previous file intact.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import h5py
import numpy as np

FORMAT = "skill_critic_ros.demos/1"
STEP_ARRAYS = {"observations": np.float32, "actions": np.float32, "rewards": np.float32,
               "terminals": np.bool_, "timeouts": np.bool_}
EPISODE_ARRAYS = {"episode_starts": np.int64, "episode_lengths": np.int64, "layout_seeds": np.int64,
                  "success": np.bool_}
REQUIRED_META = ("env_name", "env_version", "obs_labels", "agent_centric", "act_dim", "planner", "seed")
_JSON_META = ("obs_labels", "agent_centric")


class DatasetFormatError(ValueError):
    """A file is not a demonstration dataset of this format, or its arrays are inconsistent."""


@dataclass
class DemoDataset:
    """A loaded dataset: every array of the format as an attribute, plus ``meta`` (file attributes)."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminals: np.ndarray
    timeouts: np.ndarray
    episode_starts: np.ndarray
    episode_lengths: np.ndarray
    layout_seeds: np.ndarray
    success: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def num_episodes(self) -> int:
        return int(self.episode_starts.shape[0])

    @property
    def num_steps(self) -> int:
        return int(self.observations.shape[0])

    @property
    def obs_labels(self) -> tuple[str, ...]:
        return tuple(self.meta["obs_labels"])

    def episode(self, i: int) -> dict:
        """Arrays of episode ``i`` (views into the step arrays) and its per-episode values."""
        if not -self.num_episodes <= i < self.num_episodes:
            raise IndexError(f"episode {i} out of range (dataset has {self.num_episodes})")
        s, n = int(self.episode_starts[i]), int(self.episode_lengths[i])
        out = {k: getattr(self, k)[s:s + n] for k in STEP_ARRAYS}
        out["layout_seed"] = int(self.layout_seeds[i])
        out["success"] = bool(self.success[i])
        return out

    def fingerprint(self) -> str:
        """sha256 over every array (name, dtype, shape, bytes) and the observation labels.

        Independent of ``created`` and of how the data was produced (worker count), so it identifies
        the data a model was trained on.
        """
        return _fingerprint({k: getattr(self, k) for k in (*STEP_ARRAYS, *EPISODE_ARRAYS)}, self.obs_labels)


def _fingerprint(arrays: dict, obs_labels: Iterable[str]) -> str:
    h = hashlib.sha256()
    h.update(FORMAT.encode())
    h.update(json.dumps(list(obs_labels)).encode())
    for name in (*STEP_ARRAYS, *EPISODE_ARRAYS):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class DatasetWriter:
    """Streams episodes into a temporary HDF5 file; ``close()`` finalises it and renames it into place.

    Use as a context manager; on an exception the temporary file is removed and ``path`` is untouched.
    """

    def __init__(self, path: str | os.PathLike, meta: dict, chunk_steps: int = 8192) -> None:
        missing = [k for k in REQUIRED_META if k not in meta]
        if missing:
            raise ValueError(f"write_dataset: meta lacks {missing}")
        self.path = Path(path)
        self.meta = dict(meta)
        self.obs_dim = len(meta["obs_labels"])
        self.act_dim = int(meta["act_dim"])
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        self._f = h5py.File(self._tmp, "w")
        self._n = 0
        self._episodes: dict[str, list] = {k: [] for k in EPISODE_ARRAYS}
        widths = {"observations": (self.obs_dim,), "actions": (self.act_dim,)}
        for name, dtype in STEP_ARRAYS.items():
            extra = widths.get(name, ())
            self._f.create_dataset(name, shape=(0, *extra), maxshape=(None, *extra), dtype=dtype,
                                   chunks=(chunk_steps, *extra))

    def add(self, ep: dict) -> None:
        """Append one episode: dict with observations (T, D), actions (T, A), rewards, terminals,
        timeouts (T,), and layout_seed, success."""
        obs = np.asarray(ep["observations"], np.float32)
        t = obs.shape[0]
        arrays = {"observations": obs}
        for name, dtype in STEP_ARRAYS.items():
            if name != "observations":
                arrays[name] = np.asarray(ep[name], dtype)
        if t < 1:
            raise ValueError("write_dataset: empty episode")
        if obs.shape != (t, self.obs_dim) or arrays["actions"].shape != (t, self.act_dim):
            raise ValueError(f"write_dataset: episode shapes obs {obs.shape}, actions "
                             f"{arrays['actions'].shape}; expected ({t}, {self.obs_dim}) and "
                             f"({t}, {self.act_dim})")
        for name in ("rewards", "terminals", "timeouts"):
            if arrays[name].shape != (t,):
                raise ValueError(f"write_dataset: episode {name} has shape {arrays[name].shape}, expected ({t},)")
        for name, a in arrays.items():
            d = self._f[name]
            d.resize(self._n + t, axis=0)
            d[self._n:self._n + t] = a
        self._episodes["episode_starts"].append(self._n)
        self._episodes["episode_lengths"].append(t)
        self._episodes["layout_seeds"].append(int(ep.get("layout_seed", -1)))
        self._episodes["success"].append(bool(ep.get("success", False)))
        self._n += t

    def close(self) -> Path:
        f = self._f
        for name, dtype in EPISODE_ARRAYS.items():
            f.create_dataset(name, data=np.asarray(self._episodes[name], dtype=dtype).reshape(-1))
        attrs = dict(self.meta)
        attrs.setdefault("created", _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
        f.attrs["format"] = FORMAT
        for k, v in attrs.items():
            f.attrs[k] = _encode_attr(k, v)
        f.close()
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(self._tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual mode
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        try:
            self._f.close()
        finally:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "DatasetWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_dataset(path: str | os.PathLike, episodes: Iterable[dict], meta: dict) -> Path:
    """Write episodes (see DatasetWriter.add) and meta (REQUIRED_META keys, extras allowed) atomically."""
    with DatasetWriter(path, meta) as w:
        for ep in episodes:
            w.add(ep)
    return Path(path)


def _encode_attr(key: str, value):
    if key in _JSON_META or not isinstance(value, (str, int, float, bool, np.integer, np.floating)):
        return json.dumps(value if not isinstance(value, tuple) else list(value))
    return value


def _decode_attr(key: str, value):
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, str) and (key in _JSON_META or value[:1] in "[{"):
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    return value


def load_dataset(path: str | os.PathLike) -> DemoDataset:
    """Load and validate a dataset file; DatasetFormatError names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"dataset file {path} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise DatasetFormatError(f"{path}: not an HDF5 file ({e})") from e
    with f:
        fmt = _decode_attr("format", f.attrs.get("format", ""))
        if fmt != FORMAT:
            raise DatasetFormatError(f"{path}: format attribute is {fmt!r}, expected {FORMAT!r}")
        meta = {k: _decode_attr(k, v) for k, v in f.attrs.items()}
        missing = [k for k in REQUIRED_META if k not in meta]
        if missing:
            raise DatasetFormatError(f"{path}: missing file attributes {missing}")
        arrays = {}
        for name, dtype in {**STEP_ARRAYS, **EPISODE_ARRAYS}.items():
            if name not in f:
                raise DatasetFormatError(f"{path}: missing dataset '{name}'")
            a = f[name][()]
            if a.dtype != np.dtype(dtype):
                raise DatasetFormatError(f"{path}: dataset '{name}' has dtype {a.dtype}, "
                                         f"expected {np.dtype(dtype)}")
            arrays[name] = a
    _validate(path, arrays, meta)
    return DemoDataset(**arrays, meta=meta)


def _validate(path: Path, a: dict, meta: dict) -> None:
    n = a["observations"].shape[0]
    d, act = len(meta["obs_labels"]), int(meta["act_dim"])
    if a["observations"].shape != (n, d):
        raise DatasetFormatError(f"{path}: observations shape {a['observations'].shape}, expected ({n}, {d}) "
                                 f"from {d} obs_labels")
    if a["actions"].shape != (n, act):
        raise DatasetFormatError(f"{path}: actions shape {a['actions'].shape}, expected ({n}, {act})")
    for name in ("rewards", "terminals", "timeouts"):
        if a[name].shape != (n,):
            raise DatasetFormatError(f"{path}: {name} shape {a[name].shape}, expected ({n},)")
    e = a["episode_starts"].shape[0]
    for name in EPISODE_ARRAYS:
        if a[name].shape != (e,):
            raise DatasetFormatError(f"{path}: {name} shape {a[name].shape}, expected ({e},)")
    lengths = a["episode_lengths"]
    if e and (np.any(lengths < 1) or a["episode_starts"][0] != 0
              or np.any(a["episode_starts"][1:] != np.cumsum(lengths)[:-1]) or lengths.sum() != n):
        raise DatasetFormatError(f"{path}: episode_starts/episode_lengths do not tile the {n} steps")
    if e == 0 and n != 0:
        raise DatasetFormatError(f"{path}: {n} steps but no episodes")
    if not np.all(np.isfinite(a["observations"])) or not np.all(np.isfinite(a["actions"])):
        raise DatasetFormatError(f"{path}: non-finite observations or actions")
