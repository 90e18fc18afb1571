"""Growing named-array stores: the novelty archive ``a`` and the success archive ``a_s``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields

import numpy as np

from e2r.outcome import Outcomes, empty_outcomes


class ArrayStore:
    """Named arrays sharing a first axis, appended in batches, with capacity doubling.

    Field names, trailing shapes and dtypes are fixed by the first :meth:`append`. Accessors return
    read-only views of the filled part (snapshots: later appends may reallocate).
    """

    def __init__(self) -> None:
        self._data: dict[str, np.ndarray] = {}
        self._size = 0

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
    ``outcomes`` (an :class:`~e2r.outcome.Outcomes` of n_s rows), ``rollout_index`` (n_s,) int64 =
    number of rollouts told before this one (0-based evaluation id), ``generation`` (n_s,) int64 =
    generation in which it was evaluated (0 = initial population).
    """

    def __init__(self, genome_dim: int) -> None:
        self.genome_dim = int(genome_dim)
        self._store = ArrayStore()

    def __len__(self) -> int:
        return len(self._store)

    def add(self, genomes: np.ndarray, outcomes: Outcomes, rollout_index: np.ndarray, generation: np.ndarray) -> None:
        batch = {"genome": np.asarray(genomes, np.float64), "rollout_index": np.asarray(rollout_index, np.int64)}
        batch["generation"] = np.broadcast_to(np.asarray(generation, np.int64), (len(genomes),))
        batch.update({"outcome_" + f.name: getattr(outcomes, f.name) for f in fields(Outcomes)})
        self._store.append(batch)

    @property
    def genomes(self) -> np.ndarray:
        return self._store["genome"] if len(self) else np.zeros((0, self.genome_dim))

    @property
    def rollout_index(self) -> np.ndarray:
        return self._store["rollout_index"] if len(self) else np.zeros(0, np.int64)

    @property
    def generation(self) -> np.ndarray:
        return self._store["generation"] if len(self) else np.zeros(0, np.int64)

    @property
    def outcomes(self) -> Outcomes:
        """Outcome rows of the successes (an empty archive gives ``empty_outcomes(0, 0)``)."""
        if not len(self):
            return empty_outcomes(0, 0)
        return Outcomes(**{f.name: self._store["outcome_" + f.name] for f in fields(Outcomes)})

    def clear(self) -> None:
        self._store.clear()

    def state_dict(self) -> dict:
        return self._store.state_dict()

    def load_state_dict(self, state: Mapping) -> None:
        self._store.load_state_dict(state)
