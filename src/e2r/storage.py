"""Files on disk: checkpoints and repertoires, as numpy arrays + JSON. Never pickle.

* :func:`save_tree` / :func:`load_tree`: a nested dict of numpy arrays, numbers, strings, lists
  and dicts (an algorithm's ``state_dict()``) in one ``.npz`` file. Arrays are npz entries; the
  rest is JSON stored in the same file, so one ``os.replace`` publishes a checkpoint atomically.
  Loading uses ``allow_pickle=False``: opening a file someone sent you cannot run code.
* :func:`save_repertoire` / :func:`load_repertoire`: ``repertoire.npz`` + ``repertoire.json``.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from e2r.errors import E2RError

FORMAT_VERSION = 1
_JSON_KEY = "__tree__.json"


class CorruptFileError(E2RError):
    """A checkpoint or repertoire file that cannot be read back."""


def _split(tree: Any, arrays: dict[str, np.ndarray], path: str) -> Any:
    if isinstance(tree, np.ndarray):
        if tree.dtype == object:
            raise TypeError(f"object array at {path!r} cannot be stored without pickle")
        arrays[path] = tree
        return {"__array__": path}
    if isinstance(tree, dict):
        return {str(k): _split(v, arrays, f"{path}/{k}") for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [_split(v, arrays, f"{path}/{i}") for i, v in enumerate(tree)]
    if isinstance(tree, np.generic):
        return tree.item()
    if tree is None or isinstance(tree, (bool, int, float, str)):
        return tree
    raise TypeError(f"cannot store {type(tree).__name__} at {path!r} (arrays, numbers, strings, lists, dicts only)")


def _join(tree: Any, arrays) -> Any:
    if isinstance(tree, dict):
        if set(tree) == {"__array__"}:
            return arrays[tree["__array__"]]
        return {k: _join(v, arrays) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_join(v, arrays) for v in tree]
    return tree


def save_tree(path: str | os.PathLike, tree: dict, meta: dict | None = None) -> None:
    """Write ``tree`` (and JSON ``meta``) to ``path`` atomically: a temporary file, fsync, rename."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    doc = {"format_version": FORMAT_VERSION, "meta": meta or {}, "tree": _split(tree, arrays, "")}
    payload = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **{_JSON_KEY: payload}, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def load_tree(path: str | os.PathLike) -> tuple[dict, dict]:
    """Read ``(tree, meta)`` written by :func:`save_tree`; raises CorruptFileError naming the file."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            doc = json.loads(npz[_JSON_KEY].tobytes().decode())
            arrays = {k: npz[k] for k in npz.files if k != _JSON_KEY}
        if doc.get("format_version") != FORMAT_VERSION:
            raise CorruptFileError(f"{path}: format version {doc.get('format_version')!r}, expected {FORMAT_VERSION}")
        return _join(doc["tree"], arrays), doc.get("meta", {})
    except CorruptFileError:
        raise
    except FileNotFoundError:
        raise CorruptFileError(f"{path} does not exist") from None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CorruptFileError(f"{path} is corrupt or not an e2r file ({type(exc).__name__}: {exc})") from None


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write JSON atomically (temporary file then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)
