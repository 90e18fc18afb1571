"""Packs: spec TOML files, asset folders, the built-in robots and objects (pure Python, no simulator)."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

import e2r
from e2r.assets.packs import BUILTIN_DIR, check_model, object_from_toml, robot_from_toml
from e2r.errors import AssetError, UnknownNameError
from e2r.assets.registry import OBJECTS, ROBOTS, SOURCES, get_object, get_robot, model_status
from e2r.assets.specs import ObjectSpec, RobotSpec, SceneSpec

# The kuka_claw and pb_mug specs as they were written in Python before the pack format existed:
# the TOML packs must give exactly these (the physics fixtures depend on every number).
_KUKA_LIMITS = (2.96706, 2.0944, 2.96706, 2.0944, 2.96706, 2.0944, 3.05433)
KUKA_CLAW_V1 = RobotSpec(
    name="kuka_claw",
    description="Kuka iiwa 7-DoF arm + 2-finger claw gripper (pybullet_data kuka_iiwa/kuka_with_gripper2.sdf)",
    model="kuka_iiwa/kuka_with_gripper2.sdf",
    base_position=(-0.1, -0.5, -0.5),
    arm_joints=(0, 1, 2, 3, 4, 5, 6),
    arm_lower=tuple(-x for x in _KUKA_LIMITS),
    arm_upper=_KUKA_LIMITS,
    initial_arm=(0.0,) * 7,
    arm_force=(300.0,) * 7,
    arm_max_velocity=(1.0,) * 7,
    held_joints=((7, 0.0),),
    ee_link=6,
    gripper_joints=(8, 10, 11, 13),
    gripper_open=(-0.5, -0.3, 0.5, 0.3),
    gripper_closed=(-0.05, 0.1, 0.05, -0.1),
    gripper_force=(10.0, 10.0, 10.0, 10.0),
    gripper_max_velocity=2.0,
    closing_s=1.0,
    touch_links=(8, 9, 10, 11, 12, 13),
    self_collision_ignore=((4, 6), (5, 7)) + tuple((a, b) for a in range(7, 14) for b in range(a + 1, 14)),
    link_friction=tuple((link, 1.0) for link in (8, 9, 10, 11, 12, 13)),
    episode_steps=500,
    sim_steps_per_control=4,
    scene=SceneSpec(),
)
PB_MUG_V1 = ObjectSpec(
    name="pb_mug",
    description="pybullet_data objects/mug.urdf, mass set to 0.2 kg (its URDF says 1 kg with a unit inertia)",
    model="objects/mug.urdf",
    mass=0.2,
    lateral_friction=1.0,
    yaw=0.0,
)
YCB = ("apple", "chips_can", "gelatin_box", "mug", "power_drill")


def test_builtin_kuka_claw_and_pb_mug_are_the_same_specs_as_before():
    assert ROBOTS["kuka_claw"] == KUKA_CLAW_V1
    assert OBJECTS["pb_mug"] == PB_MUG_V1
    assert e2r.assets.registry.KUKA_CLAW is ROBOTS["kuka_claw"] and e2r.assets.registry.PB_MUG is OBJECTS["pb_mug"]


def test_builtin_packs_are_spec_files_in_the_package():
    assert set(ROBOTS) >= {"kuka_claw", "baxter_2f", "kuka_allegro"}
    assert set(OBJECTS) >= {"pb_mug", *YCB}
    for name in ("kuka_claw", "baxter_2f", "kuka_allegro"):
        assert (BUILTIN_DIR / "robots" / name / "robot.toml").is_file() and SOURCES[("robot", name)] == "built-in"
        assert ROBOTS[name].genome_dim == 22  # 3 x 7 joints + the closure gene (no primitive gene by default)
    for name in ("pb_mug", *YCB):
        assert (BUILTIN_DIR / "objects" / name / "object.toml").is_file()
    for name in YCB:  # their models are in the package, next to the spec file
        assert OBJECTS[name].root == str((BUILTIN_DIR / "objects" / name).resolve()) and OBJECTS[name].model == "model.urdf"
        assert OBJECTS[name].use_inertia_from_file and OBJECTS[name].mass is None
    for name in ("baxter_2f", "kuka_allegro"):
        assert ROBOTS[name].root == str((BUILTIN_DIR / "robots" / name).resolve())


def test_pack_files_ship_in_the_wheel():
    text = (Path(__file__).resolve().parents[2] / "pyproject.toml").read_text()
    assert "[tool.setuptools.package-data]" in text and '"packs/**/*"' in text
    # the licences and the provenance of the shipped models travel with them
    assert (BUILTIN_DIR / "NOTICE.md").is_file() and "CC-BY-4.0" in (BUILTIN_DIR / "NOTICE.md").read_text()
    assert {p.name for p in (BUILTIN_DIR / "LICENSES").iterdir()} >= {"CC-BY-4.0.txt", "Apache-2.0.txt",
                                                                       "BSD-3-Clause_baxter_common.txt"}


def test_import_e2r_reads_the_packs_without_pybullet():
    code = "import e2r, sys; assert 'pybullet' not in sys.modules and 'baxter_2f' in e2r.ROBOTS"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_baxter_finger_slot_and_placement_follow_the_object():
    bx = get_robot("baxter_2f")
    slots = {"apple": "slot3", "chips_can": "slot4", "mug": "slot1", "pb_mug": "slot4"}
    for obj, slot in slots.items():
        assert bx.for_object(obj).model == f"baxter_2f_{slot}.urdf"
    for obj in ("gelatin_box", "power_drill", "some_user_object"):
        assert bx.for_object(obj).model == "baxter_2f.urdf"  # slot 2
    assert bx.for_object("mug").scene.object_xy == (0.0, 0.0)
    assert bx.for_object("apple").scene.object_xy == (-0.1003, 0.2214)
    assert bx.for_object("gelatin_box").scene == bx.scene
    assert bx.for_object("mug").for_object("mug") == bx.for_object("mug")  # idempotent


def test_allegro_primitive_gene_is_an_option():
    al = get_robot("kuka_allegro")
    assert not al.use_grasp_primitive and al.n_primitives == 0 and al.genome_dim == 22
    on = dataclasses.replace(al, use_grasp_primitive=True)
    assert on.genome_dim == 23 and on.n_primitives == 7
    assert set(on.grasp_primitives[0]) == {15, 16, 17, 20, 21, 22}  # index + thumb pinch
    with pytest.raises(AssetError, match="'grasp_primitives' entry 0 names joints \\[99\\]"):
        dataclasses.replace(al, grasp_primitives=((99,),))


def test_every_builtin_setup_needs_no_asset_folder(monkeypatch):
    monkeypatch.delenv("E2R_ASSETS", raising=False)
    for spec in [*ROBOTS.values(), *OBJECTS.values()]:
        if SOURCES[("robot" if isinstance(spec, RobotSpec) else "object", spec.name)] == "built-in":
            assert model_status(spec) == "ok", spec.name
    task = e2r.make_task("baxter_2f", "mug")
    assert task.robot.root == str((BUILTIN_DIR / "robots" / "baxter_2f").resolve())
    assert task.robot.model == "baxter_2f_slot1.urdf" and task.robot.scene.object_xy == (0.0, 0.0)
    for name in YCB:
        check_model(Path(OBJECTS[name].root) / OBJECTS[name].model)  # well-formed, every mesh present


def test_user_pack_needs_the_asset_folder_for_asset_models(tmp_path, monkeypatch):
    monkeypatch.delenv("E2R_ASSETS", raising=False)
    path = _write(tmp_path / "objects" / "far_mug" / "object.toml", 'root = "assets"\nmodel = "objects/far_mug/m.urdf"\n')
    spec = object_from_toml(path)
    with pytest.raises(AssetError, match="object 'far_mug' needs the asset folder.*--assets DIR.*E2R_ASSETS"):
        e2r.make_task("kuka_claw", spec)
    assert model_status(spec).startswith("needs the asset folder")
    assert model_status(ROBOTS["kuka_claw"]) == "ok"


def test_asset_folder_must_exist(tmp_path, monkeypatch):
    with pytest.raises(AssetError, match="is not a folder"):
        e2r.make_task("kuka_claw", "pb_mug", assets=tmp_path / "nope")
    monkeypatch.setenv("E2R_ASSETS", str(tmp_path / "nope"))
    with pytest.raises(AssetError, match="E2R_ASSETS"):
        e2r.make_task("kuka_claw", "pb_mug")


def test_missing_model_in_the_asset_folder_is_named(tmp_path):
    path = _write(tmp_path / "objects" / "far_mug" / "object.toml", 'root = "assets"\nmodel = "objects/far_mug/m.urdf"\n')
    with pytest.raises(AssetError, match=f"model file not found: .*looked for {tmp_path}/objects/far_mug/m.urdf"):
        e2r.make_task("kuka_claw", "far_mug", assets=tmp_path)
    assert model_status(object_from_toml(path), tmp_path).startswith(f"missing {tmp_path}/objects/far_mug/m.urdf")


def test_a_user_pack_overrides_a_builtin_of_the_same_name_while_its_folder_is_given(tmp_path, caplog):
    builtin = get_object("mug")
    _write(tmp_path / "objects" / "mug" / "object.toml", 'root = "pybullet_data"\nmodel = "objects/mug.urdf"\nmass = 0.3\n')
    with caplog.at_level("WARNING", logger="e2r.assets.registry"):
        over = get_object("mug", tmp_path)
        get_object("mug", tmp_path)
    assert over.mass == 0.3 and over.root == "pybullet_data"
    notices = [r.getMessage() for r in caplog.records if "overrides the built-in" in r.getMessage()]
    assert notices == [f"the object pack {tmp_path.resolve() / 'objects' / 'mug'} overrides the built-in object 'mug'"]
    assert get_object("mug") == builtin and SOURCES[("object", "mug")] == "built-in"  # folder not given: the built-in


# ---------------------------------------------------------------------------------------------- user packs
def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_user_packs_in_an_asset_folder_are_found_by_name(tmp_path, monkeypatch):
    _write(tmp_path / "robots" / "soft_claw" / "robot.toml", 'extends = "kuka_claw"\ngripper_force = [5.0, 5.0, 5.0, 5.0]\n'
           "[scene]\nobject_xy = [0.05, 0.1]\n")
    _write(tmp_path / "objects" / "heavy_mug" / "object.toml",
           'root = "pybullet_data"\nmodel = "objects/mug.urdf"\nmass = 0.4\ndescription = "a heavier mug"\n')
    task = e2r.make_task("soft_claw", "heavy_mug", assets=tmp_path)
    assert task.robot == dataclasses.replace(KUKA_CLAW_V1, name="soft_claw", gripper_force=(5.0,) * 4,
                                             scene=dataclasses.replace(KUKA_CLAW_V1.scene, object_xy=(0.05, 0.1)))
    assert task.object == ObjectSpec(name="heavy_mug", model="objects/mug.urdf", mass=0.4, description="a heavier mug")
    assert get_robot("soft_claw") is task.robot  # registered by name
    assert SOURCES[("object", "heavy_mug")] == str(tmp_path.resolve() / "objects" / "heavy_mug")
    monkeypatch.setenv("E2R_ASSETS", str(tmp_path))
    _write(tmp_path / "objects" / "light_mug" / "object.toml", 'root = "pybullet_data"\nmodel = "objects/mug.urdf"\nmass = 0.1\n')
    assert get_object("light_mug").mass == 0.1  # found through $E2R_ASSETS


def test_pack_models_default_to_the_pack_folder(tmp_path):
    path = _write(tmp_path / "objects" / "thing" / "object.toml", 'model = "thing.urdf"\n')
    spec = object_from_toml(path)
    assert spec.root == str(path.parent.resolve()) and spec.name == "thing"
    with pytest.raises(AssetError, match=f"model file not found: {path.parent.resolve()}/thing.urdf"):
        e2r.make_task("kuka_claw", spec)


def test_a_pack_extending_allegro_switches_the_primitive_gene_on(tmp_path):
    _write(tmp_path / "robots" / "allegro_prim" / "robot.toml", 'extends = "kuka_allegro"\nuse_grasp_primitive = true\n')
    # the pack is in the user's folder, its model stays in the built-in pack's folder
    task = e2r.make_task("allegro_prim", "apple", assets=tmp_path)
    builtin = get_robot("kuka_allegro")
    assert task.genome_dim == 23 and task.robot.root == builtin.root
    assert task.robot == dataclasses.replace(builtin, name="allegro_prim", use_grasp_primitive=True)


@pytest.mark.parametrize(
    "text, message",
    [
        ("model = [", "is not valid TOML"),
        ('model = "x.urdf"\nmas = 1.0\n', "unknown field(s) 'mas'"),
        ('model = "x.urdf"\nmass = "heavy"\n', "field 'mass' must be a number, got 'heavy'"),
        ('model = "x.urdf"\nmass = -2.0\n', "field 'mass' must be a positive number"),
        ('model = "x.urdf"\nroot = "elsewhere"\n', "field 'root' must be"),
        ('model = "x.urdf"\nname = "other"\n', "field 'name' is 'other' but the pack's folder is 'thing'"),
        ("mass = 1.0\n", "required field(s) 'model' missing"),
        ('model = "x.urdf"\nyaw = true\n', "field 'yaw' must be a number"),
    ],
)
def test_malformed_object_spec_names_the_file_and_the_field(tmp_path, text, message):
    path = _write(tmp_path / "objects" / "thing" / "object.toml", text)
    with pytest.raises(AssetError) as err:
        object_from_toml(path)
    assert str(path) in str(err.value) and message in str(err.value)


@pytest.mark.parametrize(
    "text, message",
    [
        ('extends = "kuka_claw"\narm_upper = [1.0, 1.0]\n', "field 'arm_upper' has 2 values, expected 7"),
        ('extends = "kuka_claw"\n[scene]\ntop_z = "high"\n', "field 'scene.top_z' must be a number"),
        ('extends = "kuka_claw"\n[scene]\ntable_height = 1.0\n', "unknown field(s) 'scene.table_height'"),
        ('extends = "kuka_claw"\nheld_joints = [[7]]\n', "field 'held_joints[0]' must have 2 values"),
        ('extends = "kuka_claw"\nbase_frame = "tool"\n', "field 'base_frame' must be 'inertial' or 'link'"),
        ('extends = "ur5"\n', "field 'extends' names robot 'ur5', which is not known"),
        ('extends = "kuka_claw"\n[per_object.mug]\nslot = 3\n', "unknown field(s) 'per_object.mug.slot'"),
        ('model = "x.urdf"\n', "field 'arm_joints' is empty"),
    ],
)
def test_malformed_robot_spec_names_the_file_and_the_field(tmp_path, text, message):
    path = _write(tmp_path / "robots" / "bot" / "robot.toml", text)
    with pytest.raises(AssetError) as err:
        robot_from_toml(path, parents=ROBOTS)
    assert str(path) in str(err.value) and message in str(err.value)


def test_a_pack_with_a_builtin_name_extending_it_changes_only_what_it_sets(tmp_path, caplog):
    _write(tmp_path / "robots" / "kuka_claw" / "robot.toml", 'extends = "kuka_claw"\ngripper_force = [4.0, 4.0, 4.0, 4.0]\n')
    with caplog.at_level("WARNING", logger="e2r.assets.registry"):
        task = e2r.make_task("kuka_claw", "pb_mug", assets=tmp_path)
        e2r.assets.registry.register_folder(tmp_path)  # as `e2r robots --assets DIR` does: extends the built-in again
    assert task.robot == dataclasses.replace(KUKA_CLAW_V1, gripper_force=(4.0,) * 4)
    assert ROBOTS["kuka_claw"] == task.robot and "overrides the built-in robot 'kuka_claw'" in caplog.text
    assert get_robot("kuka_claw") == KUKA_CLAW_V1  # without the folder: the built-in


def test_unknown_name_lists_folder_packs(tmp_path):
    _write(tmp_path / "objects" / "thing" / "object.toml", 'model = "thing.urdf"\n')
    with pytest.raises(UnknownNameError, match="available objects: .*pb_mug, power_drill, thing"):
        get_object("nothing", assets=tmp_path)


# ---------------------------------------------------------------------------------------------- model files
URDF = """<?xml version="1.0"?>
<robot name="thing"><link name="base_link">
  <inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>
  <collision><geometry><mesh filename="{mesh}"/></geometry></collision>
</link></robot>
"""


def test_urdf_with_a_missing_mesh_is_named(tmp_path):
    urdf = _write(tmp_path / "thing.urdf", URDF.format(mesh="meshes/gone.obj"))
    with pytest.raises(AssetError, match=f"{urdf}: mesh file not found: {tmp_path}/meshes/gone.obj"):
        check_model(urdf)


def test_malformed_meshes_and_urdfs_are_named(tmp_path):
    _write(tmp_path / "empty.obj", "# no vertices\nf 1 2 3\n")
    with pytest.raises(AssetError, match="empty.obj is malformed: an OBJ file without vertices"):
        check_model(_write(tmp_path / "a.urdf", URDF.format(mesh="empty.obj")))
    (tmp_path / "bad.stl").write_bytes(b"\x00" * 90)
    with pytest.raises(AssetError, match="bad.stl is malformed"):
        check_model(_write(tmp_path / "b.urdf", URDF.format(mesh="bad.stl")))
    with pytest.raises(AssetError, match="c.urdf is not valid XML"):
        check_model(_write(tmp_path / "c.urdf", "<robot><link>"))
    with pytest.raises(AssetError, match="d.urdf is not a URDF: its root element is <sdf>"):
        check_model(_write(tmp_path / "d.urdf", "<sdf/>"))
    with pytest.raises(AssetError, match="must be a .urdf or .sdf file"):
        check_model(_write(tmp_path / "e.xml", "<robot/>"))
    with pytest.raises(AssetError, match="package://"):
        check_model(_write(tmp_path / "f.urdf", URDF.format(mesh="package://x/y.obj")))


def test_packs_may_extend_packs_of_the_asset_folders(tmp_path):
    _write(tmp_path / "a" / "robots" / "base_bot" / "robot.toml", 'extends = "kuka_claw"\nclosing_s = 0.5\n')
    _write(tmp_path / "b" / "robots" / "child_bot" / "robot.toml", 'extends = "base_bot"\ngripper_max_velocity = 1.0\n')
    spec = get_robot("child_bot", assets=[tmp_path / "b", tmp_path / "a"])
    assert spec.closing_s == 0.5 and spec.gripper_max_velocity == 1.0 and spec.model == KUKA_CLAW_V1.model
    _write(tmp_path / "c" / "robots" / "loop_a" / "robot.toml", 'extends = "loop_b"\n')
    _write(tmp_path / "c" / "robots" / "loop_b" / "robot.toml", 'extends = "loop_a"\n')
    with pytest.raises(AssetError, match="field 'extends' names robot 'loop_.', which is not known"):
        get_robot("loop_a", assets=tmp_path / "c")


def test_an_edited_pack_is_read_again(tmp_path):
    path = _write(tmp_path / "objects" / "cup" / "object.toml", 'root = "pybullet_data"\nmodel = "objects/mug.urdf"\nmass = 0.3\n')
    assert e2r.make_task("kuka_claw", "cup", assets=tmp_path).object.mass == 0.3
    path.write_text('root = "pybullet_data"\nmodel = "objects/mug.urdf"\nmass = 0.25\n')
    assert e2r.make_task("kuka_claw", "cup", assets=tmp_path).object.mass == 0.25
    assert get_object("cup").mass == 0.25  # registered: found without the folder too
