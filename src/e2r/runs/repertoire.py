"""The output repertoire: every successful rollout of a run, readable without e2r.

``DIR/repertoire.npz`` (numpy ``.npz``, no pickle; ``n`` successes, ``d`` genes) holds:

================== ============ ===========================================================
key                shape/dtype  content
================== ============ ===========================================================
genome             (n, d) f8    the genome in [-1, 1] (re-evaluating it reproduces the grasp)
rollout_index      (n,) i8      0-based index of the rollout in the run (budget order)
generation         (n,) i8      generation in which it was evaluated (0 = initial population)
t_touch, t_close   (n,) i8      control steps of the first touch and of the closing start
b1, b2, b4         (n, 3) f8    object position at T; end-effector position at t_touch, at T/2 (m)
b3, b5             (n, 4) f8    end-effector orientation (x, y, z, w; w >= 0) at t_touch, at T/2
contact_point      (n, 3) f8    first gripper-object contact point, object frame (m)
lift               (n,) f8      object height above its resting height at T (m)
table_contact      (n,) bool    the robot touched the table during the episode
ee_path            (m, 3) f4    end-effector positions up to t_touch, all successes concatenated
ee_path_offsets    (n + 1,) i8  success i's path is ``ee_path[offsets[i]:offsets[i + 1]]``
================== ============ ===========================================================

``DIR/repertoire.json`` records the format version, the count, this table's field names and the
run's robot, object, algorithm and seed.
"""

from __future__ import annotations

import json
import logging
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from e2r.errors import E2RError
from e2r.runs.storage import atomic_path, npz_problem, write_json

log = logging.getLogger(__name__)

FORMAT = "e2r.repertoire/1"
_ROW_FIELDS = ("t_touch", "t_close", "b1", "b2", "b3", "b4", "b5", "contact_point", "lift", "table_contact")


def save_repertoire(out_dir: str | Path, successes, meta: dict) -> None:
    """Write ``successes`` (an :class:`e2r.core.archive.SuccessArchive`) into ``out_dir``."""
    out = Path(out_dir)
    o = successes.descriptor_outcomes
    n = len(successes)
    arrays: dict[str, np.ndarray] = {
        "genome": np.asarray(successes.genomes, np.float64).reshape(n, successes.genome_dim),
        "rollout_index": np.asarray(successes.rollout_index, np.int64),
        "generation": np.asarray(successes.generation, np.int64),
    }
    for name in _ROW_FIELDS:
        arrays[name] = np.asarray(getattr(o, name))
    flat, offsets = successes.paths()
    arrays["ee_path"] = np.asarray(flat, np.float32).reshape(-1, 3)
    arrays["ee_path_offsets"] = np.asarray(offsets, np.int64)
    with atomic_path(out / "repertoire.npz") as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    write_json(out / "repertoire.json", {"format": FORMAT, "n": n, "fields": sorted(arrays), **meta})


def subset_arrays(arrays: dict[str, np.ndarray], idx: np.ndarray) -> dict[str, np.ndarray]:
    """The repertoire arrays of successes ``idx`` (in that order), paths re-concatenated."""
    idx = np.asarray(idx, np.int64).reshape(-1)
    off = np.asarray(arrays["ee_path_offsets"], np.int64)
    n = len(off) - 1
    out = {k: np.asarray(v)[idx] for k, v in arrays.items()
           if k not in ("ee_path", "ee_path_offsets") and np.ndim(v) >= 1 and len(v) == n}
    lengths = off[idx + 1] - off[idx]
    new_off = np.zeros(len(idx) + 1, np.int64)
    new_off[1:] = np.cumsum(lengths)
    rows = np.concatenate([np.arange(off[i], off[i + 1]) for i in idx]) if len(idx) else np.zeros(0, np.int64)
    out["ee_path"] = np.asarray(arrays["ee_path"]).reshape(-1, 3)[rows]
    out["ee_path_offsets"] = new_off
    return out


def save_arrays(out_dir: str | Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write repertoire ``arrays`` (the module table's keys) and ``meta`` into ``out_dir``."""
    out = Path(out_dir)
    n = len(arrays["ee_path_offsets"]) - 1
    tmp = out / "repertoire.npz.tmp"
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    tmp.replace(out / "repertoire.npz")
    meta = {k: v for k, v in meta.items() if k not in ("format", "n", "fields")}
    write_json(out / "repertoire.json", {"format": FORMAT, "n": n, "fields": sorted(arrays), **meta})


@dataclass
class Repertoire:
    """A loaded repertoire: ``arrays`` (see the module table) and ``meta`` (repertoire.json)."""

    arrays: dict[str, np.ndarray]
    meta: dict
    robustness: object = None
    """The run's :class:`e2r.runs.scores.Robustness` (``e2r robustness``), or None when not computed."""

    def __len__(self) -> int:
        return int(self.meta["n"])

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.__dict__["arrays"][name]
        except KeyError:
            raise AttributeError(name) from None

    def path(self, i: int) -> np.ndarray:
        """(len, 3) end-effector path of success ``i`` up to t_touch (m)."""
        off = self.arrays["ee_path_offsets"]
        return self.arrays["ee_path"][off[i] : off[i + 1]]

    def to_dataframe(self):
        """One row per success as a ``pandas.DataFrame`` (needs the optional ``pandas``: ``pip install
        'e2r[data]'``). Columns: ``rollout_index``, ``generation``, ``t_touch``, ``t_close``, ``lift``
        (m), ``table_contact``, ``path_len`` (points of the end-effector path), vectors split per
        component (``b1_x``/``_y``/``_z``, ``b3_qx``/``_qy``/``_qz``/``_qw``, ``contact_point_x``..., in
        m) and ``genome_0`` .. ``genome_{d-1}``. The paths stay in :meth:`path`. A run without a
        success gives an empty DataFrame with the same columns."""
        try:
            import pandas as pd
        except ImportError:
            raise E2RError("Repertoire.to_dataframe needs pandas: pip install 'e2r[data]' (or pandas)") from None
        a = self.arrays
        n = len(self)
        cols: dict[str, np.ndarray] = {}
        for name in ("rollout_index", "generation", "t_touch", "t_close", "lift", "table_contact"):
            cols[name] = np.asarray(a[name]).reshape(n)
        cols["path_len"] = np.diff(np.asarray(a["ee_path_offsets"], np.int64))
        for name in ("b1", "b2", "b4", "contact_point"):
            for j, axis in enumerate("xyz"):
                cols[f"{name}_{axis}"] = np.asarray(a[name]).reshape(n, 3)[:, j]
        for name in ("b3", "b5"):
            for j, axis in enumerate(("qx", "qy", "qz", "qw")):
                cols[f"{name}_{axis}"] = np.asarray(a[name]).reshape(n, 4)[:, j]
        genome = np.asarray(a["genome"])
        dim = genome.shape[1] if genome.ndim == 2 else int(self.meta.get("genome_dim") or genome.size // max(n, 1))
        genome = genome.reshape(n, dim)  # reshape(0, -1) cannot infer the genes of an empty repertoire
        for j in range(genome.shape[1]):
            cols[f"genome_{j}"] = genome[:, j]
        return pd.DataFrame(cols)


def load_repertoire(run_dir: str | Path) -> Repertoire:
    """Read ``run_dir/repertoire.npz`` and ``repertoire.json`` (no pickle)."""
    d = Path(run_dir)
    try:
        meta = json.loads((d / "repertoire.json").read_text())
    except FileNotFoundError as exc:
        raise E2RError(f"no repertoire in {d} ({exc.filename} is missing)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise E2RError(f"{d / 'repertoire.json'} is corrupt ({type(exc).__name__}); resume the run (e2r run --resume "
                       f"{d}) to write it again from its checkpoint") from None
    npz_path = d / "repertoire.npz"
    try:
        with np.load(npz_path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except FileNotFoundError as exc:
        raise E2RError(f"no repertoire in {d} ({exc.filename} is missing)") from None
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        raise E2RError(f"{npz_path} is {npz_problem(npz_path, exc)}; resume the run (e2r run --resume {d}) to "
                       "write it again from its checkpoint") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else None
        raise E2RError(f"{d}/repertoire.json has format {got!r}, expected {FORMAT!r}")
    from e2r.runs.scores import load_robustness

    try:
        rob = load_robustness(d)
    except E2RError as exc:  # the repertoire itself is fine: load it, say why its scores are not there
        log.warning("%s", exc)
        rob = None
    return Repertoire(arrays, meta, rob)
