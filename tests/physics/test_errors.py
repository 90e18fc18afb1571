"""Bad input gets a clear error naming the problem."""

import dataclasses

import numpy as np
import pytest

from e2r import E2RError, make_task
from e2r.errors import AssetError, GenomeError, UnknownNameError
from e2r.assets.registry import KUKA_CLAW, PB_MUG
from e2r.physics.pybullet import PyBulletWorld as World


def test_unknown_robot_lists_valid_names():
    with pytest.raises(UnknownNameError, match="unknown robot 'ur5'; available robots: baxter_2f, kuka_allegro, kuka_claw"):
        make_task("ur5", "pb_mug")


def test_unknown_object_lists_valid_names():
    with pytest.raises(UnknownNameError, match="unknown object 'banana'; available objects: apple, .*pb_mug"):
        make_task("kuka_claw", "banana")


def test_bad_genome_shape_and_nan(claw_task):
    with pytest.raises(GenomeError, match=r"shape \(n, 22\)"):
        claw_task.evaluate(np.zeros((2, 21)))
    with pytest.raises(GenomeError, match="finite"):
        claw_task.evaluate(np.full((1, 22), np.nan))


def test_missing_model_file_is_named(tmp_path):
    spec = dataclasses.replace(PB_MUG, name="ghost", model="ghost.urdf", root=str(tmp_path))
    with pytest.raises(AssetError, match="ghost.urdf"):
        World(KUKA_CLAW, spec)


def test_malformed_model_file_is_named(tmp_path):
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name=")
    spec = dataclasses.replace(PB_MUG, name="broken", model="broken.urdf", root=str(tmp_path))
    with pytest.raises(AssetError, match="broken.urdf"):
        World(KUKA_CLAW, spec)


def test_spec_field_errors_name_the_field():
    with pytest.raises(AssetError, match="'arm_upper' has 6 values, expected 7"):
        dataclasses.replace(KUKA_CLAW, arm_upper=KUKA_CLAW.arm_upper[:6])
    with pytest.raises(AssetError, match="'mass'"):
        dataclasses.replace(PB_MUG, mass=-1.0)


def test_object_that_does_not_rest_is_refused():
    floating = dataclasses.replace(PB_MUG, name="dropped", spawn_height=0.6)  # still falling after settling? no: lands
    w = World(KUKA_CLAW, floating)  # a drop from 60 cm still comes to rest: accepted
    w.close()
    far = dataclasses.replace(KUKA_CLAW, scene=dataclasses.replace(KUKA_CLAW.scene, object_xy=(3.0, 3.0)))
    with pytest.raises(AssetError, match="does not rest on the table"):
        World(far, PB_MUG)


def test_user_errors_are_e2r_errors():
    assert issubclass(UnknownNameError, E2RError) and issubclass(AssetError, E2RError)


ROD = """<?xml version="1.0"?>
<robot name="rod"><link name="base_link">
  <inertial><origin xyz="0.03 0 0.15"/><mass value="0.1"/><inertia ixx="7.5e-4" ixy="0" ixz="0" iyy="7.5e-4" iyz="0" izz="5e-6"/></inertial>
  <collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.01" length="0.3"/></geometry></collision>
</link></robot>
"""


def test_object_that_tips_over_is_refused_with_the_fix(tmp_path):
    (tmp_path / "rod.urdf").write_text(ROD)  # a 30 cm rod standing on its end, centre of mass beside its base
    rod = dataclasses.replace(PB_MUG, name="rod", model="rod.urdf", root=str(tmp_path), mass=None)
    with pytest.raises(AssetError, match="object 'rod' does not stay where it is spawned while settling: .*turned 90 deg"
                                         ".*stable resting pose.*import-object"):
        World(KUKA_CLAW, rod)


def test_pack_with_a_missing_mesh_is_refused_before_loading(tmp_path):
    (tmp_path / "thing.urdf").write_text(ROD.replace('<cylinder radius="0.01" length="0.3"/>', '<mesh filename="thing.obj"/>'))
    spec = dataclasses.replace(PB_MUG, name="thing", model="thing.urdf", root=str(tmp_path))
    with pytest.raises(AssetError, match=f"thing.urdf: mesh file not found: {tmp_path}/thing.obj"):
        World(KUKA_CLAW, spec)
