"""Growing named-array stores: the novelty archive ``a`` and the success archive ``a_s``."""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import fields

import numpy as np

from e2r.outcome import Outcomes, empty_outcomes


_EPOCHS = itertools.count()


class ArrayStore:
    """Named arrays sharing a first axis, appended in batches, with capacity doubling.

    Field names, trailing shapes and dtypes are fixed by the first :meth:`append`. Accessors return
    read-only views of the filled part (snapshots: later appends may reallocate). Rows are never
    changed once appended: :attr:`epoch` (unique per store and per :meth:`clear`) and the length
    tell a cache built over rows ``[0, len)`` whether it still holds.
    """

    def __init__(self) -> None:
        self._data: dict[str, np.ndarray] = {}
        self._size = 0
        self.epoch = next(_EPOCHS)

    def __len__(self) -> int:
        return self._size

    @property
    def names(self) -> list[str]:
        return list(self._data)

    def __getitem__(self, name: str) -> np.ndarray:
        view = self._data[name][: self._size]
        view.flags.writeable = False
        return view

    def append(self, batch: Mapping[str, np.ndarray]) -> None:
        """Append ``batch`` (name -> (n, ...) arrays, every field, equal n)."""
        batch = {name: np.asarray(a) for name, a in batch.items()}
        lengths = {len(a) for a in batch.values()}
        if len(lengths) != 1:
            raise ValueError(f"all fields must have the same length, got {sorted(lengths)}")
        n = lengths.pop()
        if not self._data:
            self._data = {name: np.empty((max(16, 2 * n), *a.shape[1:]), a.dtype) for name, a in batch.items()}
        elif set(batch) != set(self._data):
            raise ValueError(f"fields {sorted(batch)} do not match the store's {sorted(self._data)}")
        capacity = len(next(iter(self._data.values())))
        if self._size + n > capacity:
            capacity = max(2 * capacity, self._size + n)
            for name, a in self._data.items():
                grown = np.empty((capacity, *a.shape[1:]), a.dtype)
                grown[: self._size] = a[: self._size]
                self._data[name] = grown
        for name, a in batch.items():
            self._data[name][self._size : self._size + n] = a
        self._size += n

    def clear(self) -> None:
        """Empty the store (fields are redefined by the next append)."""
        self._data, self._size = {}, 0
        self.epoch = next(_EPOCHS)

    def state_dict(self) -> dict:
        return {"size": self._size, "fields": {name: a[: self._size].copy() for name, a in self._data.items()}}

    def load_state_dict(self, state: Mapping) -> None:
        self.clear()
        if state["fields"]:
            self.append({name: np.asarray(a) for name, a in state["fields"].items()})
        if len(self) != int(state["size"]):
            raise ValueError(f"store size {state['size']} does not match its arrays ({len(self)} rows)")


class SuccessArchive:
    """The success archive ``a_s`` (the repertoire): every successful rollout told so far.

    Attributes (read-only views, ``n_s = len(archive)``): ``genomes`` (n_s, genome_dim) float64,
    ``rollout_index`` (n_s,) int64 = number of rollouts told before this one (0-based evaluation
    id), ``generation`` (n_s,) int64 = generation in which it was evaluated (0 = initial population).

    End-effector paths are stored ragged (only the finite points up to touch, float32, plus
    offsets: :meth:`paths`), not NaN-padded to the episode length: 100k successes with touches
    around step 220 take ~260 MB instead of ~600 MB. :meth:`rows` gives full Outcomes rows (the
    padded path rebuilt) for a few successes, :attr:`outcomes` for all of them (costly for big
    archives), :attr:`descriptor_outcomes` every field but the path (no copy).
    """

    def __init__(self, genome_dim: int) -> None:
        self.genome_dim = int(genome_dim)
        self._store = ArrayStore()
        self._points = ArrayStore()
        self._T = 0

    def __len__(self) -> int:
        return len(self._store)

    @property
    def epoch(self) -> int:
        """Changes when the archive is cleared or loaded (rows ``[0, len)`` are otherwise never
        changed): caches built over the archive check it (see :class:`ArrayStore`)."""
        return self._store.epoch

    def add(self, genomes: np.ndarray, outcomes: Outcomes, rollout_index: np.ndarray, generation: np.ndarray) -> None:
        batch = {"genome": np.asarray(genomes, np.float64), "rollout_index": np.asarray(rollout_index, np.int64)}
        batch["generation"] = np.broadcast_to(np.asarray(generation, np.int64), (len(genomes),))
        batch.update({"outcome_" + name: getattr(outcomes, name) for name in _ROW_FIELDS})
        paths = np.asarray(outcomes.ee_path)
        finite = np.all(np.isfinite(paths), axis=2)  # (n, T): a prefix (NaN after touch)
        batch["path_len"] = finite.sum(axis=1).astype(np.int64)
        self._store.append(batch)
        self._T = max(self._T, paths.shape[1])
        if finite.any():
            self._points.append({"p": paths[finite].astype(np.float32)})

    @property
    def genomes(self) -> np.ndarray:
        return self._store["genome"] if len(self) else np.zeros((0, self.genome_dim))

    @property
    def rollout_index(self) -> np.ndarray:
        return self._store["rollout_index"] if len(self) else np.zeros(0, np.int64)

    @property
    def generation(self) -> np.ndarray:
        return self._store["generation"] if len(self) else np.zeros(0, np.int64)

    def paths(self) -> tuple[np.ndarray, np.ndarray]:
        """Paths up to touch, ragged: ``(flat (m, 3) float32, offsets (n_s + 1,) int64)``; success
        ``i``'s path is ``flat[offsets[i]:offsets[i + 1]]`` (world frame, m)."""
        off = np.zeros(len(self) + 1, np.int64)
        if len(self):
            np.cumsum(self._store["path_len"], out=off[1:])
        flat = self._points["p"] if len(self._points) else np.zeros((0, 3), np.float32)
        return flat, off

    @property
    def descriptor_outcomes(self) -> Outcomes:
        """Outcomes of every success with an empty path axis (``ee_path`` (n_s, 0, 3)): for descriptors."""
        if not len(self):
            return empty_outcomes(0, 0)
        return Outcomes(ee_path=np.zeros((len(self), 0, 3), np.float32),
                        **{name: self._store["outcome_" + name] for name in _ROW_FIELDS})

    def rows(self, idx: np.ndarray) -> Outcomes:
        """Full Outcomes rows ``idx`` (k,), their NaN-padded ``ee_path`` (k, T, 3) rebuilt."""
        idx = np.asarray(idx, np.int64).reshape(-1)
        flat, off = self.paths()
        ee = np.full((len(idx), self._T, 3), np.nan, np.float32)
        for j, i in enumerate(idx):
            seg = flat[off[i] : off[i + 1]]
            ee[j, : len(seg)] = seg
        return Outcomes(ee_path=ee, **{name: np.array(self._store["outcome_" + name][idx]) for name in _ROW_FIELDS})

    @property
    def outcomes(self) -> Outcomes:
        """Outcome rows of all successes with padded paths (an empty archive gives ``empty_outcomes(0, 0)``)."""
        if not len(self):
            return empty_outcomes(0, 0)
        return self.rows(np.arange(len(self)))

    def clear(self) -> None:
        self._store.clear()
        self._points.clear()

    def state_dict(self) -> dict:
        return {"rows": self._store.state_dict(), "points": self._points.state_dict(), "episode_steps": self._T}

    def load_state_dict(self, state: Mapping) -> None:
        self.clear()
        if "rows" not in state:  # e2r 0.1 checkpoints: one store with NaN-padded outcome_ee_path
            fields_ = dict(state["fields"])
            ee = fields_.pop("outcome_ee_path", None)
            if not fields_:
                return
            self.add(fields_["genome"], Outcomes(ee_path=np.asarray(ee),
                                                 **{n: fields_["outcome_" + n] for n in _ROW_FIELDS}),
                     fields_["rollout_index"], fields_["generation"])
            return
        self._store.load_state_dict(state["rows"])
        self._points.load_state_dict(state["points"])
        self._T = int(state["episode_steps"])
        n_points = int(self._store["path_len"].sum()) if len(self) else 0
        if n_points != len(self._points):
            raise ValueError(f"success archive: path lengths sum to {n_points} but {len(self._points)} points are stored")


_ROW_FIELDS = tuple(f.name for f in fields(Outcomes) if f.name != "ee_path")
