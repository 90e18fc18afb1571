"""How hard the gripper squeezes a held object, on both backends: the gripper joints' motor forces.

    python benchmarks/grip_force.py [--robots baxter_2f,kuka_claw,kuka_allegro] [--objects gelatin_box,apple]

For every robot x object, each backend rolls out its own stored scripted grasps
(``tests/fixtures/<robot>_grasps.npz`` for PyBullet, ``<robot>_grasps_mujoco.npz`` for MuJoCo) and
reads, at the last control step before the hold (the object lifted), every gripper joint's motor
force or torque: PyBullet's ``appliedJointMotorTorque``, MuJoCo's ``actuator_force``. Printed per
pair and backend, as a Markdown row: the mean absolute force per gripper joint over the grasps that
succeed, and the pack's force limit. A velocity servo that pushes with less than the limit when
stalled (MuJoCo's, ``kv = f / v_max``) squeezes softer than a motor constraint (PyBullet's).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from e2r import make_task

FIXTURES = Path(__file__).resolve().parents[1] / "tests" / "fixtures"
sys.path.insert(0, str(FIXTURES))
from make_fixtures import grasps_file  # noqa: E402  (tests/fixtures: the one rule for the file names)


def gripper_forces(task, genome: np.ndarray) -> tuple[bool, np.ndarray]:
    """(success, |force| per gripper joint (N or N m) at control step T - 1) of one rollout."""
    w = task.world
    r = w.robot_spec
    T = w.controller.T
    got: list[np.ndarray] = []

    def hook(t: int) -> None:
        if t != T - 1:
            return
        if w.backend == "mujoco":
            import mujoco

            ids = [mujoco.mj_name2id(w.m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"a{j}") for j in r.gripper_joints]
            got.append(np.abs(w.d.actuator_force[ids]).copy())
        else:
            from e2r._pybullet import pb

            got.append(np.array([abs(pb.getJointState(w.robot, j, physicsClientId=w.cid)[3])
                                 for j in r.gripper_joints]))

    out = w.rollout_one(genome, on_step=hook)
    return bool(out.success[0]), got[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="baxter_2f,kuka_claw,kuka_allegro")
    ap.add_argument("--objects", default="gelatin_box,apple")
    args = ap.parse_args()
    print("| robot | object | backend | grasps held | mean gripper force per joint (N or N m) | pack's limit |")
    print("|---|---|---|---|---|---|")
    for robot in args.robots.split(","):
        for obj in args.objects.split(","):
            for sim in ("pybullet", "mujoco"):
                with np.load(grasps_file(robot, sim)) as z:
                    g = z[f"{obj}_success"]
                task = make_task(robot, obj, sim=sim)
                forces = []
                for x in g:
                    ok, f = gripper_forces(task, x)
                    if ok:
                        forces.append(f)
                lim = task.world.robot_spec.gripper_force
                mean = np.mean(forces, axis=0) if forces else np.full(len(lim), np.nan)
                print(f"| {robot} | {obj} | {sim} | {len(forces)} / {len(g)} | "
                      f"{', '.join(f'{v:.1f}' for v in mean)} | {', '.join(f'{v:g}' for v in lim)} |", flush=True)
                task.close()


if __name__ == "__main__":
    main()
