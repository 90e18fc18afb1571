"""Writers of re-run grasps: plain JSON and CSV per grasp, robomimic-style HDF5.

Every writer is used as ``w = Writer(tmp_path, meta); w.add(recording, row); ...; w.close()``;
the caller renames ``tmp_path`` to the output path once all grasps are written. ``meta`` describes
the run (see :func:`e2r.export.run_meta`), ``row`` the grasp's repertoire entry and scores.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from e2r.errors import E2RError
from e2r.export.trajectory import CONTACT_FLAGS, GraspRecording

POSE = ("x", "y", "z", "qx", "qy", "qz", "qw")


def _r(a: np.ndarray, nd: int = 6) -> list:
    """A float array as nested lists rounded to ``nd`` decimals (NaN as None)."""
    a = np.round(np.asarray(a, np.float64), nd)
    return np.where(np.isnan(a), None, a).tolist() if np.isnan(a).any() else a.tolist()


def grasp_summary(rec: GraspRecording, row: dict) -> dict:
    """The per-grasp facts shared by every format."""
    return {"index": rec.index, **row, "success": rec.success, "reproduced": rec.reproduced,
            "t_touch": rec.t_touch, "stored_t_touch": rec.stored_t_touch, "t_close": rec.t_close,
            "commands": len(rec), "episode_steps": rec.episode_steps}


class JsonWriter:
    """``OUT/index.json`` (the run, the units, every grasp's summary) and ``OUT/grasp_<i>.json``.

    A grasp file holds ``command`` (``time_s``, ``arm_positions`` (n, n_arm) rad,
    ``gripper_fraction`` (n,), ``gripper_positions`` (n, n_grip)): a ROS ``JointTrajectory`` is one
    point per row with ``time_from_start = time_s``; and ``measured`` (n + 1 states: ``time_s``,
    ``arm_positions``, ``arm_velocities``, ``gripper_positions``, ``ee_pose``, ``object_pose`` as
    x, y, z, qx, qy, qz, qw, and the contact flags).
    """

    def __init__(self, path: Path, meta: dict) -> None:
        self.path, self.meta, self.grasps = path, meta, []
        path.mkdir(parents=True)

    def add(self, rec: GraspRecording, row: dict) -> None:
        name = f"grasp_{rec.index:05d}.json"
        summary = grasp_summary(rec, row)
        doc = {
            "format": "e2r.grasp-trajectory/1",
            **summary,
            "robot": self.meta["robot"], "object": self.meta["object"],
            "control_period_s": self.meta["control_period_s"],
            "arm_joints": self.meta["arm_joints"], "arm_units": self.meta["arm_units"],
            "gripper_joints": self.meta["gripper_joints"], "gripper_units": self.meta["gripper_units"],
            "command": {
                "time_s": _r(rec.command_time),
                "arm_positions": _r(rec.arm_command),
                "gripper_fraction": _r(rec.gripper_fraction),
                "gripper_positions": _r(rec.gripper_command),
            },
            "measured": {
                "time_s": _r(rec.state_time),
                "arm_positions": _r(rec.arm_position),
                "arm_velocities": _r(rec.arm_velocity),
                "gripper_positions": _r(rec.gripper_position),
                "ee_pose": _r(rec.ee_pose), "object_pose": _r(rec.object_pose), "pose_fields": list(POSE),
                **{f"contact_{f}": rec.contacts[:, j].tolist() for j, f in enumerate(CONTACT_FLAGS)},
            },
        }
        (self.path / name).write_text(json.dumps(doc, separators=(",", ":")) + "\n")
        self.grasps.append({**summary, "file": name})

    def close(self) -> None:
        doc = {"format": "e2r.grasp-trajectories/1", **self.meta, "grasps": self.grasps}
        (self.path / "index.json").write_text(json.dumps(doc, indent=1) + "\n")


class CsvWriter:
    """``OUT/grasps.csv`` (one row per grasp), ``OUT/meta.json``, and per grasp
    ``grasp_<i>_command.csv`` (time_s, arm joints [rad], gripper_fraction, gripper joints) and
    ``grasp_<i>_measured.csv`` (time_s, joints, ee and object poses, contact flags 0/1)."""

    def __init__(self, path: Path, meta: dict) -> None:
        self.path, self.meta, self.rows = path, meta, []
        path.mkdir(parents=True)

    def add(self, rec: GraspRecording, row: dict) -> None:
        m = self.meta
        arm = [f"{j} [{u}]" for j, u in zip(m["arm_joints"], m["arm_units"])]
        grip = [f"{j} [{u}]" for j, u in zip(m["gripper_joints"], m["gripper_units"])]
        base = self.path / f"grasp_{rec.index:05d}"
        cmd = np.column_stack([rec.command_time, rec.arm_command, rec.gripper_fraction, rec.gripper_command])
        _write_csv(base.with_name(base.name + "_command.csv"), ["time_s", *arm, "gripper_fraction", *grip], cmd)
        meas = np.column_stack([rec.state_time, rec.arm_position, rec.gripper_position, rec.ee_pose, rec.object_pose,
                                rec.contacts.astype(np.float64)])
        head = (["time_s", *arm, *grip, *[f"ee_{p}" for p in POSE], *[f"object_{p}" for p in POSE],
                 *[f"contact_{f}" for f in CONTACT_FLAGS]])
        _write_csv(base.with_name(base.name + "_measured.csv"), head, meas, ints=len(CONTACT_FLAGS))
        self.rows.append(grasp_summary(rec, row))

    def close(self) -> None:
        keys = list(dict.fromkeys(k for r in self.rows for k in r))
        with open(self.path / "grasps.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, keys)
            w.writeheader()
            w.writerows(self.rows)
        (self.path / "meta.json").write_text(json.dumps(self.meta, indent=1) + "\n")


def _write_csv(path: Path, header: list[str], data: np.ndarray, ints: int = 0) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in data:
            vals = [f"{v:.6g}" for v in row[: len(row) - ints]] + [str(int(v)) for v in row[len(row) - ints:]]
            w.writerow(vals)


def _h5py():
    try:
        import h5py
    except ImportError:
        raise E2RError("--format hdf5 needs h5py: pip install 'e2r[export]'") from None
    return h5py


class Hdf5Writer:
    """One HDF5 file in robomimic's layout.

    ``data`` (attrs ``total``: samples over all demos, ``env_args``: JSON ``{"env_name", "type",
    "env_kwargs"}``), ``data/demo_<k>`` (attr ``num_samples``) with ``actions`` (n, n_arm + 1) =
    arm joint targets (rad) and gripper fraction, ``obs/<key>`` and ``next_obs/<key>`` (n, ...) =
    measured state before / after each action, ``rewards`` (n,) = 1 on the states where the object
    is held (success reached: the hold phase of a success), ``dones`` (n,) = 1 on the last step,
    ``states`` (n, d_state) = arm and gripper joints and object pose; ``mask/reproduced`` lists the
    demos whose re-run succeeded with the stored first-touch step. Obs keys: ``robot0_joint_pos``,
    ``robot0_joint_vel``, ``robot0_gripper_qpos``, ``robot0_eef_pos``, ``robot0_eef_quat``,
    ``object`` (position and quaternion), ``contacts`` (CONTACT_FLAGS as 0/1), and
    ``agentview_image`` (H, W, 3) uint8 when images are recorded.
    """

    def __init__(self, path: Path, meta: dict) -> None:
        h5py = _h5py()
        self.meta = meta
        self.f = h5py.File(path, "w")
        self.data = self.f.create_group("data")
        self.total = 0
        self.k = 0
        self.reproduced: list[str] = []

    def add(self, rec: GraspRecording, row: dict) -> None:
        name = f"demo_{self.k}"
        self.k += 1
        g = self.data.create_group(name)
        n = len(rec)
        g.attrs["num_samples"] = n
        for key, value in grasp_summary(rec, row).items():
            if value is not None:
                g.attrs[key] = value
        g.create_dataset("actions", data=np.column_stack([rec.arm_command, rec.gripper_fraction]))
        obs = {
            "robot0_joint_pos": rec.arm_position, "robot0_joint_vel": rec.arm_velocity,
            "robot0_gripper_qpos": rec.gripper_position, "robot0_eef_pos": rec.ee_pose[:, :3],
            "robot0_eef_quat": rec.ee_pose[:, 3:], "object": rec.object_pose,
            "contacts": rec.contacts.astype(np.float64),
        }
        if rec.images is not None:
            obs["agentview_image"] = rec.images
        for group, sl in (("obs", slice(0, n)), ("next_obs", slice(1, n + 1))):
            og = g.create_group(group)
            for key, value in obs.items():
                kw = {"compression": "gzip", "compression_opts": 4} if value.dtype == np.uint8 else {}
                og.create_dataset(key, data=value[sl], **kw)
        g.create_dataset("states", data=np.column_stack([rec.arm_position, rec.gripper_position, rec.object_pose])[:n])
        rewards = np.zeros(n)
        if rec.success:
            rewards[rec.episode_steps:] = 1.0  # the hold: the object is lifted and held
        dones = np.zeros(n, np.int64)
        dones[-1] = 1
        g.create_dataset("rewards", data=rewards)
        g.create_dataset("dones", data=dones)
        self.total += n
        if rec.reproduced:
            self.reproduced.append(name)

    def close(self) -> None:
        m = self.meta
        self.data.attrs["total"] = self.total
        self.data.attrs["env_args"] = json.dumps({
            "env_name": f"e2r/{m['robot']}/{m['object']}",
            "type": 2,  # robomimic EnvType.GYM_TYPE: not a robosuite env; e2r re-creates it from env_kwargs
            "env_kwargs": m,
        })
        mask = self.f.create_group("mask")
        mask.create_dataset("reproduced", data=np.array(self.reproduced, dtype="S"))
        mask.create_dataset("all", data=np.array([f"demo_{i}" for i in range(self.k)], dtype="S"))
        self.f.close()
