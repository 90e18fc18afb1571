"""Bad input gets a clear error naming the problem."""

import dataclasses

import numpy as np
import pytest

from e2r import E2RError, make_task
from e2r.errors import AssetError, GenomeError, UnknownNameError
from e2r.registry import KUKA_CLAW, PB_MUG
from e2r.sim import World


def test_unknown_robot_lists_valid_names():
    with pytest.raises(UnknownNameError, match="unknown robot 'ur5'; available robots: kuka_claw"):
        make_task("ur5", "pb_mug")


def test_unknown_object_lists_valid_names():
    with pytest.raises(UnknownNameError, match="unknown object 'banana'; available objects: pb_mug"):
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
