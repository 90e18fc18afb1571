"""Files on disk: checkpoints and repertoires, as numpy arrays + JSON. Never pickle.

* :func:`save_tree` / :func:`load_tree`: a nested dict of numpy arrays, numbers, strings, lists
  and dicts (an algorithm's ``state_dict()``) in one ``.npz`` file. Arrays are npz entries; the
  rest is JSON stored in the same file, so one ``os.replace`` publishes a checkpoint atomically.
  Loading uses ``allow_pickle=False``: opening a file someone sent you cannot run code.
* :func:`~e2r.runs.repertoire.save_repertoire` / :func:`~e2r.runs.repertoire.load_repertoire`:
  ``repertoire.npz`` + ``repertoire.json``.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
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


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield ``path.tmp`` to write; on success it replaces ``path`` (one rename), on any error it
    is removed and ``path`` is left as it was."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:  # pragma: no cover - e.g. the file system went read-only
            pass
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(path)  # name the file being written (numpy's writers do not)
        raise


def save_tree(path: str | os.PathLike, tree: dict, meta: dict | None = None) -> None:
    """Write ``tree`` (and JSON ``meta``) to ``path`` atomically: a temporary file, fsync, rename
    (a failed write, e.g. a full disk, leaves the previous file intact and no temporary file)."""
    arrays: dict[str, np.ndarray] = {}
    doc = {"format_version": FORMAT_VERSION, "meta": meta or {}, "tree": _split(tree, arrays, "")}
    payload = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **{_JSON_KEY: payload}, **arrays)
        fh.flush()
        os.fsync(fh.fileno())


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
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error, json.JSONDecodeError,
            UnicodeDecodeError) as exc:
        raise CorruptFileError(f"{path} is {npz_problem(path, exc)}") from None


def npz_problem(path: Path, exc: BaseException) -> str:
    """What is wrong with the ``.npz`` file ``path`` that raised ``exc`` on reading (a phrase
    without numpy's advice, e.g. never "allow_pickle=True")."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError as err:
        return f"unreadable ({err.strerror or err})"
    if head != b"PK\x03\x04":
        return "not an .npz archive (not written by e2r, or overwritten)"
    if isinstance(exc, (zipfile.BadZipFile, EOFError, zlib.error)):
        return "truncated or damaged (an interrupted copy or a full disk?)"
    if isinstance(exc, KeyError):
        return "an .npz archive but not an e2r file (no e2r header)"
    return f"corrupt ({type(exc).__name__})"


def npy_problem(p: Path) -> str:
    """Why ``np.load(p, allow_pickle=False)`` failed, as a phrase (never numpy's pickle advice)."""
    try:
        with open(p, "rb") as fh:
            head = fh.read(6)
            if head != b"\x93NUMPY":
                return "an .npz archive, not a single .npy array" if head[:4] == b"PK\x03\x04" else "not a .npy file"
            fh.seek(0)
            version = np.lib.format.read_magic(fh)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            dtype = read(fh)[2]
    except (OSError, ValueError, EOFError):
        return "a truncated or damaged .npy file"
    if dtype.hasobject:
        return "an array of Python objects (pickled), which e2r never loads"
    return "a truncated or damaged .npy file"


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write JSON atomically (temporary file then rename; no temporary file left on failure)."""
    text = json.dumps(obj, indent=2, sort_keys=False) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text)
