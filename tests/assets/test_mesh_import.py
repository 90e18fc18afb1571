"""``e2r assets import-object``: a mesh becomes an object pack that rests on the table."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from e2r.errors import AssetError
from e2r.assets.mesh_import import import_object
from e2r.assets.meshes import principal_axes, read_mesh, read_pieces, solid_properties, write_obj


def _box(lx: float, ly: float, lz: float) -> np.ndarray:
    return np.array([[x, y, z] for x in (0, lx) for y in (0, ly) for z in (0, lz)], float)


def test_mass_properties_of_a_box_and_of_two_pieces():
    p = solid_properties([_box(1.0, 2.0, 3.0)], mass=6.0)
    assert p.volume == pytest.approx(6.0)
    np.testing.assert_allclose(p.com, [0.5, 1.0, 1.5])
    np.testing.assert_allclose(p.inertia, np.diag([6 * (4 + 9) / 12, 6 * (1 + 9) / 12, 6 * (1 + 4) / 12]), atol=1e-12)
    # two unit cubes side by side = a 2 x 1 x 1 box (uniform density over the pieces)
    two = solid_properties([_box(1, 1, 1), _box(1, 1, 1) + [1, 0, 0]], mass=2.0)
    ref = solid_properties([_box(2, 1, 1)], mass=2.0)
    np.testing.assert_allclose(two.com, ref.com)
    np.testing.assert_allclose(two.inertia, ref.inertia, atol=1e-12)
    moments, axes = principal_axes(ref.inertia)
    assert np.linalg.det(axes) == pytest.approx(1.0) and moments.min() == pytest.approx(2 * 2 / 12)


def test_obj_and_stl_readers_agree(tmp_path):
    import pybullet_data

    v, f = read_mesh(Path(pybullet_data.getDataPath()) / "duck.obj")
    assert v.shape[1] == 3 and f.shape[1] == 3 and f.max() < len(v)
    # the same triangles as a binary STL
    tri = v[f].astype("<f4")
    rec = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = tri
    (tmp_path / "duck.stl").write_bytes(b"\0" * 80 + np.uint32(len(f)).tobytes() + rec.tobytes())
    v2, f2 = read_mesh(tmp_path / "duck.stl")
    assert len(f2) == len(f)
    np.testing.assert_allclose(np.sort(v2[f2].reshape(-1, 3), axis=0), np.sort(tri.reshape(-1, 3), axis=0), atol=1e-6)
    write_obj(tmp_path / "w.obj", v2, f2)
    assert len(read_pieces(tmp_path / "w.obj")) == 1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(mesh="nope.obj", name="x", mass=1.0), "mesh file not found"),
        (dict(name="bad name", mass=1.0), "is not a valid pack name"),
        (dict(name="x", mass=-1.0), "--mass must be a positive number"),
        (dict(name="x", mass=1.0, scale=0.0), "--scale must be a positive number"),
        (dict(name="x", mass=1.0, resolution=10), "resolution must be in"),
    ],
)
def test_bad_arguments_are_named(tmp_path, kwargs, message):
    import pybullet_data

    kwargs.setdefault("mesh", str(Path(pybullet_data.getDataPath()) / "duck.obj"))
    if kwargs["mesh"] == "nope.obj":
        kwargs["mesh"] = str(tmp_path / "nope.obj")
    with pytest.raises(AssetError, match=message):
        import_object(out=tmp_path, **kwargs)


def test_malformed_mesh_is_named(tmp_path):
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(AssetError, match="flat.obj is malformed"):
        import_object(tmp_path / "flat.obj", "flat", 0.1, out=tmp_path)
    (tmp_path / "junk.stl").write_bytes(b"\x01\x02garbage")
    with pytest.raises(AssetError, match="junk.stl is malformed"):
        import_object(tmp_path / "junk.stl", "junk", 0.1, out=tmp_path)


@pytest.mark.sim
def test_duck_becomes_a_pack_that_rests_on_every_table(tmp_path):
    import pybullet_data

    from e2r import make_task
    from e2r._pybullet import pb
    from e2r.assets.packs import object_from_toml

    rep = import_object(Path(pybullet_data.getDataPath()) / "duck.obj", "duck", 0.1, scale=0.05, out=tmp_path,
                        resolution=20_000)
    pack = tmp_path / "objects" / "duck"
    assert rep.folder == pack and rep.pieces >= 1
    for name in ("model.urdf", "collision.obj", "visual.obj", "object.toml", "duck.mtl"):
        assert (pack / name).is_file(), name
    assert 0.05 < max(rep.size) < 0.12 and 0.0 < rep.com_height < rep.size[2]  # a ~10 cm duck
    assert rep.drop_tilt_deg < 2.0 and rep.drop_drift < 2e-3
    spec = object_from_toml(pack / "object.toml")
    assert spec.name == "duck" and spec.root == str(pack.resolve()) and spec.use_inertia_from_file
    # it is found by name in the asset folder and rests still, upright, in the kuka_claw scene
    task = make_task("kuka_claw", "duck", assets=tmp_path)
    try:
        w = task.world
        info = pb.getDynamicsInfo(w.obj, -1, physicsClientId=w.cid)
        assert info[0] == pytest.approx(0.1)
        rest = np.array(w.info.rest_position)
        assert rest[2] - w.info.table_top_z == pytest.approx(rep.com_height, abs=3e-3)
        w.reset()
        for _ in range(240):
            pb.stepSimulation(physicsClientId=w.cid)
        drift = np.linalg.norm(np.array(pb.getBasePositionAndOrientation(w.obj, physicsClientId=w.cid)[0]) - rest)
        assert drift < 2e-3
    finally:
        task.close()
    with pytest.raises(AssetError, match="already exists"):
        import_object(Path(pybullet_data.getDataPath()) / "duck.obj", "duck", 0.1, scale=0.05, out=tmp_path)


@pytest.mark.sim
def test_cli_import_object_prints_one_line(tmp_path):
    import pybullet_data

    mesh = Path(pybullet_data.getDataPath()) / "duck.obj"
    res = subprocess.run([sys.executable, "-m", "e2r.cli", "assets", "import-object", str(mesh), "--name", "duck",
                          "--mass", "0.1", "--scale", "0.05", "--out", str(tmp_path), "--resolution", "20000"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("\n") == 1 and f"wrote {tmp_path}/objects/duck" in res.stdout and res.stderr == ""
    listing = subprocess.run([sys.executable, "-m", "e2r.cli", "objects", "--assets", str(tmp_path)],
                             capture_output=True, text=True, check=True).stdout
    row = next(line for line in listing.splitlines() if line.startswith("duck\t"))
    assert "models: ok" in row and str(tmp_path / "objects" / "duck") in row
    again = subprocess.run([sys.executable, "-m", "e2r.cli", "assets", "import-object", str(mesh), "--name", "duck",
                            "--mass", "0.1", "--out", str(tmp_path)], capture_output=True, text=True)
    assert again.returncode == 2 and "already exists" in again.stderr and "Traceback" not in again.stderr


def test_vhacd_works_after_coacd_was_asked_for(tmp_path):
    """CoACD loaded before pybullet breaks pybullet's V-HACD in that process; coacd_version (which
    every CoACD use goes through) loads pybullet first. Fresh process: the test session has pybullet."""
    pytest.importorskip("coacd")
    code = ("import pathlib, sys, pybullet_data; from e2r.assets.decompose import coacd_version; coacd_version(); "
            "from e2r.assets.mesh_import import import_object; "
            "r = import_object(pathlib.Path(pybullet_data.getDataPath()) / 'duck.obj', 'duck', 0.1, scale=0.05, "
            "out=pathlib.Path(sys.argv[1]), resolution=20_000); print(r.pieces)")
    res = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-500:]
    assert int(res.stdout.split()[-1]) >= 1


def test_a_plain_box_imports_and_decomposes_without_a_gimbal_lock_warning(tmp_path, capsys):
    """The principal axes of a 2 x 5 x 9 cm box are a pitch of 90 degrees: scipy's as_euler warns
    "Gimbal lock detected" (the rpy is still right); e2r neither shows it nor writes "1 convex pieces"."""
    import warnings

    from scipy.spatial import ConvexHull
    from scipy.spatial.transform import Rotation

    from e2r.assets.meshes import urdf_rpy
    from e2r.cli import main

    v = _box(0.02, 0.05, 0.09)
    faces = ConvexHull(v).simplices.copy()
    for i, t in enumerate(faces):  # outward normals
        if np.dot(np.cross(v[t[1]] - v[t[0]], v[t[2]] - v[t[0]]), v[t[0]] - v.mean(0)) < 0:
            faces[i] = t[[0, 2, 1]]
    write_obj(tmp_path / "box.obj", v, faces)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails the test
        assert main(["assets", "import-object", str(tmp_path / "box.obj"), "--name", "box", "--mass", "0.1",
                     "--out", str(tmp_path), "--resolution", "20000"]) == 0
        out = capsys.readouterr().out
        assert "(1 convex piece, " in out
        axes = principal_axes(solid_properties([v], 0.1).inertia)[1]
        np.testing.assert_allclose(Rotation.from_euler("xyz", urdf_rpy(axes)).as_matrix(), axes, atol=1e-9)
        if importlib.util.find_spec("coacd") is not None:
            assert main(["assets", "decompose", str(tmp_path / "objects" / "box"), "--max-pieces", "2"]) == 0
            assert ": 1 convex piece; " in capsys.readouterr().out
