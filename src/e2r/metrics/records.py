"""A run's ``metrics.jsonl``: one JSON record per generation, read back as dicts or a DataFrame."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path


from e2r.errors import MetricsError

log = logging.getLogger(__name__)

def read_metrics_jsonl(path: str | os.PathLike) -> list[dict]:
    """The records of a run's ``metrics.jsonl`` (a file or its run directory); a torn last line is dropped."""
    p = Path(path)
    if p.is_dir():
        p = p / "metrics.jsonl"
    try:
        lines = p.read_text().splitlines()
    except FileNotFoundError:
        raise MetricsError(f"{p} is missing: not an e2r run directory") from None
    out = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1:
                log.warning("%s: dropping a torn last line", p)
                break
            raise MetricsError(f"{p}:{i + 1} is not JSON") from None
    return out


def flatten_record(record: dict, prefix: str = "") -> dict:
    """One metrics record with nested tables flattened into dotted keys
    (``{"novelty": {"b1": {"mean": m}}}`` -> ``{"novelty.b1.mean": m}``)."""
    flat: dict = {}
    for k, v in record.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            flat.update(flatten_record(v, key + "."))
        else:
            flat[key] = v
    return flat


def load_metrics(path: str | os.PathLike):
    """A run's ``metrics.jsonl`` (file or run directory) as a ``pandas.DataFrame``, one row per
    generation, nested fields flattened (:func:`flatten_record`: ``eligible.b1``,
    ``novelty.b1.mean``, ...); a field missing from a line is NaN. Needs the optional ``pandas``
    (``pip install 'e2r[data]'``); without it use ``[flatten_record(r) for r in read_metrics_jsonl(p)]``."""
    try:
        import pandas as pd
    except ImportError:
        raise MetricsError("load_metrics needs pandas: pip install 'e2r[data]' (or pandas)") from None
    return pd.DataFrame([flatten_record(r) for r in read_metrics_jsonl(path)])


