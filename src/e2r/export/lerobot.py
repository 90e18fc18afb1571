"""``--format lerobot``: a LeRobot dataset (codebase version v2.1, images stored in the parquet files).

One episode per grasp, one frame per control step (``fps`` = the control rate, 60 Hz for the
built-in robots): ``observation.state`` (arm and gripper joint positions, end-effector and object
poses, contact flags), ``action`` (arm joint targets in rad and the gripper fraction),
``next.reward`` (1 while the object is held in the hold phase of a success), ``next.done`` (last
frame), ``timestamp`` (s from the start), and ``observation.images.front`` (H, W, 3) when images
are recorded. The task string names the robot and the object.

Two writers produce the same dataset:

* when the ``lerobot`` library is importable, :class:`LeRobotApiWriter` uses its own API
  (``LeRobotDataset.create`` / ``add_frame`` / ``save_episode``);
* otherwise :class:`ParquetWriter` writes the same on-disk layout with pyarrow alone
  (``meta/info.json``, ``meta/episodes.jsonl``, ``meta/tasks.jsonl``, ``meta/episodes_stats.jsonl``,
  ``data/chunk-000/episode_000000.parquet`` with the Hugging Face ``datasets`` feature metadata),
  because ``lerobot`` does not install CPU-only here (see docs/export.md). ``E2R_LEROBOT_WRITER=pyarrow``
  forces it. Only an ImportError of ``lerobot`` (not installed, or installed without one of its own
  dependencies) switches to it, with one warning line; any other error raised while importing
  ``lerobot`` propagates.
"""

from __future__ import annotations

import io
import json
import logging
import os
from pathlib import Path

import numpy as np

from e2r.errors import E2RError
from e2r.export.trajectory import CONTACT_FLAGS, GraspRecording

log = logging.getLogger(__name__)

CODEBASE_VERSION = "v2.1"
CHUNK_SIZE = 1000
IMAGE_KEY = "observation.images.front"
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}


def writer_class():
    """The library's writer when ``lerobot`` imports, else the pyarrow one (after an ImportError
    only, with a warning naming it; other import errors propagate); one-line error without either."""
    if os.environ.get("E2R_LEROBOT_WRITER") != "pyarrow":
        try:
            from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: F401
        except ImportError as exc:  # not installed, or installed without one of its dependencies
            why = " ".join(str(exc).split())
            log.warning("lerobot is not importable (%s): the LeRobot dataset is written by e2r's pyarrow writer "
                        "(ParquetWriter) instead; E2R_LEROBOT_WRITER=pyarrow chooses it without this warning", why)
        else:
            return LeRobotApiWriter
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        raise E2RError("--format lerobot needs pyarrow (or the lerobot library): pip install 'e2r[lerobot]'") from None
    return ParquetWriter


def features(meta: dict, image: tuple[int, int] | None) -> dict:
    """LeRobot feature specs (dtype, shape as a tuple, names) of the e2r dataset."""
    pose = ("x", "y", "z", "qx", "qy", "qz", "qw")
    state = ([f"{j}.pos" for j in meta["arm_joints"]] + [f"{j}.pos" for j in meta["gripper_joints"]]
             + [f"ee.{p}" for p in pose] + [f"object.{p}" for p in pose] + [f"contact.{f}" for f in CONTACT_FLAGS])
    action = [f"{j}.target" for j in meta["arm_joints"]] + ["gripper.fraction"]
    out = {
        "observation.state": {"dtype": "float32", "shape": (len(state),), "names": state},
        "action": {"dtype": "float32", "shape": (len(action),), "names": action},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    }
    if image is not None:
        w, h = image
        out[IMAGE_KEY] = {"dtype": "image", "shape": (h, w, 3), "names": ["height", "width", "channel"]}
    return out


def frames(rec: GraspRecording) -> dict[str, np.ndarray]:
    """Per-frame arrays of one grasp: frame t = the state before command t, and command t."""
    n = len(rec)
    state = np.column_stack([rec.arm_position[:n], rec.gripper_position[:n], rec.ee_pose[:n], rec.object_pose[:n],
                             rec.contacts[:n].astype(np.float64)]).astype(np.float32)
    action = np.column_stack([rec.arm_command, rec.gripper_fraction]).astype(np.float32)
    reward = np.zeros(n, np.float32)
    if rec.success:
        reward[rec.episode_steps:] = 1.0
    done = np.zeros(n, bool)
    done[-1] = True
    out = {"observation.state": state, "action": action, "next.reward": reward, "next.done": done,
           "timestamp": rec.command_time.astype(np.float32)}
    if rec.images is not None:
        out[IMAGE_KEY] = rec.images[:n]
    return out


def _task(meta: dict) -> str:
    return f"grasp the {meta['object']} with the {meta['robot']} and lift it"


def _fps(meta: dict) -> int:
    fps = 1.0 / meta["control_period_s"]
    if abs(fps - round(fps)) > 1e-6:
        raise E2RError(f"LeRobot needs an integer frame rate; the control rate is {fps:.4g} Hz: use --format hdf5")
    return int(round(fps))


class LeRobotApiWriter:
    """A LeRobot dataset written through ``lerobot``'s own ``LeRobotDataset`` API."""

    backend = "lerobot"

    def __init__(self, path: Path, meta: dict) -> None:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        self.path, self.meta, self.ds = path, meta, None
        self._cls = LeRobotDataset

    def _open(self, image) -> None:
        m = self.meta
        self.ds = self._cls.create(f"e2r/{m['robot']}_{m['object']}", fps=_fps(m), features=features(m, image),
                                   root=self.path, robot_type=m["robot"], use_videos=False)

    def add(self, rec: GraspRecording, row: dict) -> None:
        if self.ds is None:
            self._open(None if rec.images is None else (rec.images.shape[2], rec.images.shape[1]))
        f = frames(rec)
        task = _task(self.meta)
        for t in range(len(rec)):
            frame = {k: (np.array([v[t]]) if v.ndim == 1 else v[t]) for k, v in f.items() if k != "timestamp"}
            self.ds.add_frame(frame, task=task, timestamp=float(f["timestamp"][t]))
        self.ds.save_episode()
        _append_grasp(self.path, rec, row)

    def close(self) -> None:
        if self.ds is None:
            raise E2RError("no grasp was exported")
        _write_e2r_meta(self.path, self.meta, self.backend)


class ParquetWriter:
    """The same LeRobot v2.1 layout, written with pyarrow (no lerobot, torch or datasets needed)."""

    backend = "pyarrow"

    def __init__(self, path: Path, meta: dict) -> None:
        self.path, self.meta = path, meta
        self.fps = _fps(meta)
        path.mkdir(parents=True)
        (path / "meta").mkdir()
        self.episodes = 0
        self.total = 0
        self.feats: dict | None = None

    def add(self, rec: GraspRecording, row: dict) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        image = None if rec.images is None else (rec.images.shape[2], rec.images.shape[1])
        if self.feats is None:
            self.feats = features(self.meta, image)
        f = frames(rec)
        n, ep = len(rec), self.episodes
        cols: dict[str, pa.Array] = {}
        for key in ("observation.state", "action"):
            v = f[key]
            cols[key] = pa.FixedSizeListArray.from_arrays(pa.array(v.ravel(), pa.float32()), v.shape[1])
        cols["next.reward"] = pa.array(f["next.reward"], pa.float32())
        cols["next.done"] = pa.array(f["next.done"], pa.bool_())
        if IMAGE_KEY in f:
            cols[IMAGE_KEY] = pa.array([{"bytes": _png(im), "path": None} for im in f[IMAGE_KEY]],
                                       pa.struct([("bytes", pa.binary()), ("path", pa.string())]))
        cols["timestamp"] = pa.array(f["timestamp"], pa.float32())
        cols["frame_index"] = pa.array(np.arange(n), pa.int64())
        cols["episode_index"] = pa.array(np.full(n, ep), pa.int64())
        cols["index"] = pa.array(np.arange(self.total, self.total + n), pa.int64())
        cols["task_index"] = pa.array(np.zeros(n, np.int64), pa.int64())
        table = pa.table(cols).replace_schema_metadata({"huggingface": json.dumps({"info": {"features": _hf_features(self.feats)}})})
        out = self.path / DATA_PATH.format(episode_chunk=ep // CHUNK_SIZE, episode_index=ep)
        out.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, out)
        stats = {k: _stats(v, k == IMAGE_KEY) for k, v in f.items()}
        stats["frame_index"] = _stats(np.arange(n))
        stats["episode_index"] = _stats(np.full(n, ep))
        stats["index"] = _stats(np.arange(self.total, self.total + n))
        stats["task_index"] = _stats(np.zeros(n, np.int64))
        _append_jsonl(self.path / "meta/episodes.jsonl", {"episode_index": ep, "tasks": [_task(self.meta)], "length": n})
        _append_jsonl(self.path / "meta/episodes_stats.jsonl", {"episode_index": ep, "stats": stats})
        self.episodes += 1
        self.total += n
        _append_grasp(self.path, rec, row)

    def close(self) -> None:
        if self.feats is None:
            raise E2RError("no grasp was exported")
        info = {
            "codebase_version": CODEBASE_VERSION, "robot_type": self.meta["robot"],
            "total_episodes": self.episodes, "total_frames": self.total, "total_tasks": 1, "total_videos": 0,
            "total_chunks": (self.episodes - 1) // CHUNK_SIZE + 1, "chunks_size": CHUNK_SIZE, "fps": self.fps,
            "splits": {"train": f"0:{self.episodes}"}, "data_path": DATA_PATH, "video_path": None,
            "features": {**self.feats, **DEFAULT_FEATURES},
        }
        (self.path / "meta/info.json").write_text(json.dumps(info, indent=4))
        _append_jsonl(self.path / "meta/tasks.jsonl", {"task_index": 0, "task": _task(self.meta)})
        _write_e2r_meta(self.path, self.meta, self.backend)


def _hf_features(feats: dict) -> dict:
    """Hugging Face ``datasets`` feature metadata, as ``lerobot`` (``get_hf_features_from_features``) makes it."""
    out = {}
    for key, ft in {**feats, **DEFAULT_FEATURES}.items():
        if ft["dtype"] == "image":
            out[key] = {"_type": "Image"}
        elif list(ft["shape"]) == [1]:
            out[key] = {"dtype": ft["dtype"], "_type": "Value"}
        else:
            out[key] = {"feature": {"dtype": ft["dtype"], "_type": "Value"}, "length": int(ft["shape"][0]),
                        "_type": "Sequence"}
    return out


def _stats(v: np.ndarray, image: bool = False) -> dict:
    """min, max, mean, std, count over frames (images: per channel, in [0, 1], shape (3, 1, 1))."""
    if image:
        x = v.astype(np.float64) / 255.0  # (n, H, W, 3)
        axes = (0, 1, 2)
        return {"min": x.min(axis=axes).reshape(3, 1, 1).tolist(), "max": x.max(axis=axes).reshape(3, 1, 1).tolist(),
                "mean": x.mean(axis=axes).reshape(3, 1, 1).tolist(), "std": x.std(axis=axes).reshape(3, 1, 1).tolist(),
                "count": [len(v)]}
    x = v.reshape(len(v), -1)
    if x.dtype == bool:
        return {"min": x.min(0).tolist(), "max": x.max(0).tolist(), "mean": x.mean(0).tolist(),
                "std": x.std(0).tolist(), "count": [len(v)]}
    xf = x.astype(np.float64)
    cast = (lambda a: a.astype(np.int64).tolist()) if x.dtype.kind in "iu" else (lambda a: a.tolist())
    return {"min": cast(x.min(0)), "max": cast(x.max(0)), "mean": xf.mean(0).tolist(), "std": xf.std(0).tolist(),
            "count": [len(v)]}


def _png(im: np.ndarray) -> bytes:
    try:
        from PIL import Image
    except ImportError:
        raise E2RError("LeRobot images are PNG files: install Pillow: pip install 'e2r[viz]'") from None
    buf = io.BytesIO()
    Image.fromarray(im).save(buf, format="PNG")
    return buf.getvalue()


def _append_jsonl(path: Path, doc: dict) -> None:
    with open(path, "a") as fh:
        fh.write(json.dumps(doc) + "\n")


def _append_grasp(path: Path, rec: GraspRecording, row: dict) -> None:
    from e2r.export.writers import grasp_summary

    _append_jsonl(path / "meta/e2r_grasps.jsonl", grasp_summary(rec, row))


def _write_e2r_meta(path: Path, meta: dict, backend: str) -> None:
    """``meta/e2r.json``: the run, joint names and units, which writer wrote the dataset."""
    (path / "meta/e2r.json").write_text(json.dumps({**meta, "writer": backend}, indent=1) + "\n")
