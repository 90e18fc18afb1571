"""The robustness scores stored beside a repertoire (``robustness.npz`` + ``robustness.json``), read
back: the file side of ``e2r robustness`` (:mod:`e2r.analysis.robustness` computes and writes them;
its docstring describes the arrays). Here, below the analysis, so that loading a repertoire can
attach its scores without importing the code that computes them."""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from e2r.errors import E2RError

FORMAT = "e2r.robustness/1"
"""Format tag of ``robustness.json``."""


@dataclass
class Robustness:
    """Loaded ``robustness.npz`` + ``robustness.json`` (see the module docstring)."""

    arrays: dict[str, np.ndarray]
    meta: dict

    @property
    def criteria(self) -> list[str]:
        return list(self.meta["trials"])

    @property
    def grasp_index(self) -> np.ndarray:
        return self.arrays["grasp_index"]

    def score(self, criterion: str, n_repertoire: int | None = None) -> np.ndarray:
        """Scores of ``criterion`` by evaluated grasp (m,), or by repertoire row (``n_repertoire``,)
        with NaN for the rows not evaluated."""
        if f"{criterion}_score" not in self.arrays:
            raise E2RError(f"no {criterion!r} scores in this robustness file (it has {', '.join(self.criteria)}); "
                           f"run e2r robustness DIR --criteria {criterion}")
        s = self.arrays[f"{criterion}_score"]
        if n_repertoire is None:
            return s
        out = np.full(n_repertoire, np.nan)
        out[self.grasp_index] = s
        return out

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]


def paths(run_dir: Path) -> tuple[Path, Path]:
    return run_dir / "robustness.npz", run_dir / "robustness.json"


def load_robustness(run_dir: str | Path) -> Robustness | None:
    """The robustness file of ``run_dir``, or None when there is none. Raises E2RError when corrupt."""
    npz_path, json_path = paths(Path(run_dir))
    if not json_path.exists():
        return None
    try:
        meta = json.loads(json_path.read_text())
        with np.load(npz_path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError as exc:
        raise E2RError(f"{run_dir}: {exc.filename} is missing; rerun e2r robustness {run_dir} --force") from None
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:  # JSONDecodeError is a ValueError
        why = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise E2RError(f"{run_dir}: the robustness file is corrupt ({why}); "
                       f"rerun e2r robustness {run_dir} --force") from None
    if meta.get("format") != FORMAT:
        raise E2RError(f"{json_path} has format {meta.get('format')!r}, expected {FORMAT!r}; rerun with --force")
    return Robustness(arrays, meta)


__all__ = ["FORMAT", "Robustness", "load_robustness", "paths"]
