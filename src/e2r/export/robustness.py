"""The robustness hook: per-grasp robustness scores stored beside a repertoire, where present.

:func:`robustness_scores` returns ``{criterion: (n,) float64}`` (a success fraction in [0, 1] per
repertoire row, NaN where a grasp was not scored) or ``{}`` when the run has none. It reads
``e2r.analysis.robustness.load_robustness(run_dir)`` (``robustness.npz`` + ``robustness.json``, written by
``e2r robustness``): every criterion's ``score(criterion, n)``. Without that module, or for a file
in another layout, it falls back to ``DIR/robustness.npz`` read without pickle: ``<c>_score``
arrays (or bare ``<c>`` arrays) placed on repertoire rows by ``grasp_index`` when present.
A file that is there but cannot be read (truncated, not an npz, pickled) is an :class:`E2RError`
naming it and the fix (``e2r robustness DIR --force``), never read as "no scores".
Nothing here simulates.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from e2r.errors import E2RError

ROBUSTNESS_FILE = "robustness.npz"
_NOT_SCORES = ("_trials", "_k", "_n", "_lo", "_hi", "_weighted")


def _from_library(d: Path, n: int) -> dict[str, np.ndarray] | None:
    try:
        from e2r.analysis.robustness import load_robustness
    except ImportError:
        return None
    res = load_robustness(d)  # None without a file; E2RError (one line) when corrupt
    if res is None:
        return {}
    out = {}
    for c in res.criteria:
        if f"{c}_score" in res.arrays:
            out[c] = np.asarray(res.score(c, n), np.float64)
    return out


def robustness_scores(run_dir: str | Path, n: int) -> dict[str, np.ndarray]:
    """Per-grasp robustness scores of the ``n`` grasps of the run in ``run_dir`` (``{}`` if none)."""
    d = Path(run_dir)
    got = _from_library(d, n)
    if got:
        return got
    f = d / ROBUSTNESS_FILE
    if not f.is_file():
        return {}
    try:
        with np.load(f, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        why = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise E2RError(f"{f} is not a readable robustness file ({why}); recompute it with "
                       f"e2r robustness {d} --force") from None
    rows = arrays.pop("grasp_index", None)
    m = n if rows is None else len(rows)
    out: dict[str, np.ndarray] = {}
    for key, a in arrays.items():
        if key.endswith(_NOT_SCORES) or key in ("seed", "index", "indices", "rollout_index"):
            continue
        if a.ndim != 1 or len(a) != m or a.dtype.kind not in "fiu":
            continue
        name = key[: -len("_score")] if key.endswith("_score") else key
        full = np.full(n, np.nan)
        if rows is None:
            full[:] = a
        else:
            ok = (rows >= 0) & (rows < n)
            full[rows[ok]] = a[ok]
        out[name] = full
    return out
