"""Convex decomposition (CoACD) and the collision-vs-visual error: known answers, determinism, bad input."""

import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from e2r.assets.decompose import collision_error, convex_decomposition, decompose_pack, surface_distance
from e2r.errors import AssetError
from e2r.assets.meshes import read_mesh, read_pieces, write_obj

pytest.importorskip("coacd", reason="CoACD is not installed (pip install 'e2r[decompose]')")


def box(half: float, center=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """A closed cube mesh, outward triangles."""
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * half + center
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
                  [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return v, f


def l_prism(size: float = 0.05, height: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """An L-shaped prism (two 1 x 1 squares on a 2 x 1 bar, x size metres), closed: not convex."""
    poly = np.array([(1, 1), (1, 2), (0, 2), (0, 0), (2, 0), (2, 1)], float) * size  # fan from the reflex vertex
    n = len(poly)
    v = np.vstack([np.c_[poly, np.zeros(n)], np.c_[poly, np.full(n, height)]])
    faces = []
    for k in range(1, n - 1):
        faces.append([0, k + 1, k])  # bottom, facing down
        faces.append([n, n + k, n + k + 1])  # top
    for k in range(n):
        a, b = k, (k + 1) % n
        faces += [[a, b, n + b], [a, n + b, n + a]]
    return v, np.array(faces)


def test_error_of_nested_cubes_is_the_gap():
    big, small = box(0.05), box(0.04)
    # the collision is the small cube inside the visual big one: 10 mm gap everywhere
    e = collision_error(big, [small[0]], samples=4000)
    assert e.collision_to_visual_mean_mm == pytest.approx(10.0, abs=1e-6)
    assert e.collision_to_visual_max_mm == pytest.approx(10.0, abs=1e-6)
    assert 10.0 <= e.visual_to_collision_mean_mm < 10.0 * np.sqrt(3) and e.visual_to_collision_max_mm <= 10 * np.sqrt(3) + 1e-6
    # a cube against its own hull: no error
    assert collision_error(big, [big[0]], samples=2000).max_mm < 1e-6
    # a fat collision: the visual is inside it (0 one way), the collision's faces 10 mm out
    fat = collision_error(small, [big[0]], samples=2000)
    assert fat.visual_to_collision_max_mm == 0.0 and fat.collision_to_visual_mean_mm >= 10.0 - 1e-9


def test_surface_distance_is_exact_off_the_faces():
    v, f = box(0.05)
    pts = np.array([[0.0, 0.0, 0.08], [0.06, 0.06, 0.0], [0.07, 0.07, 0.07], [0.0, 0.0, 0.0]])
    d = surface_distance(pts, v, f)
    assert d == pytest.approx([0.03, np.sqrt(2) * 0.01, np.sqrt(3) * 0.02, 0.05], abs=1e-12)


def test_decomposition_is_deterministic_and_respects_max_pieces():
    v, f = l_prism()
    a = convex_decomposition(v, f, max_pieces=4)
    b = convex_decomposition(v, f, max_pieces=4)
    assert 2 <= len(a) <= 4 and len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    one = convex_decomposition(v, f, max_pieces=1)
    assert len(one) == 1
    e_many, e_one = collision_error((v, f), a), collision_error((v, f), one)
    assert e_many.max_mm < e_one.max_mm  # the hull fills the L's notch: 1 piece is worse


def _pack(tmp_path: Path, visual: bool = True) -> Path:
    folder = tmp_path / "objects" / "ell"
    folder.mkdir(parents=True)
    v, f = l_prism()
    write_obj(folder / "visual.obj", v, f)
    vis = ('<visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><mesh filename="visual.obj" scale="1 1 1"/></geometry></visual>'
           if visual else "")
    (folder / "model.urdf").write_text(
        f'<?xml version="1.0"?>\n<robot name="ell"><link name="base_link"><inertial><origin xyz="0 0 0"/>'
        f'<mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>{vis}'
        '<collision><geometry><box size="0.1 0.1 0.02"/></geometry></collision></link></robot>\n')
    (folder / "object.toml").write_text('description = "an L, 1 convex piece"\nmodel = "model.urdf"\n')
    return folder


def test_decompose_pack_writes_pieces_urdf_and_record(tmp_path):
    folder = _pack(tmp_path)
    rep = decompose_pack(folder, max_pieces=3)
    assert len(read_pieces(folder / "collision.obj")) == rep.pieces <= 3
    rec = tomllib.loads((folder / "collision.toml").read_text())
    assert rec["pieces"] == rep.pieces and rec["decomposer"] == "coacd" and rec["seed"] == 0 and rec["max_pieces"] == 3
    assert rec["error"]["mean_mm"] == round(rep.error.mean_mm, 3)
    urdf = (folder / "model.urdf").read_text()
    assert 'filename="collision.obj"' in urdf and "<box" not in urdf
    assert f"an L, {rep.pieces} convex pieces" in (folder / "object.toml").read_text()
    # the pack loads and rests as an object of a real task
    import e2r

    task = e2r.make_task("kuka_claw", "ell", assets=tmp_path)
    assert task.world.info.settle_speed < 5e-3
    task.close()


def e2r_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "e2r.cli", *args], capture_output=True, text=True)


def _one_line(res: subprocess.CompletedProcess, *needles: str) -> None:
    assert res.returncode == 2 and "Traceback" not in res.stderr and res.stderr.count("\n") == 1, res.stderr
    for n in needles:
        assert n in res.stderr, res.stderr


def test_bad_input_is_one_line(tmp_path):
    folder = _pack(tmp_path)
    _one_line(e2r_cli("assets", "decompose", str(folder), "--max-pieces", "0"), "--max-pieces must be an integer >= 1")
    (folder / "visual.obj").write_text("this is not a mesh\nf 1 2 3\n")
    _one_line(e2r_cli("assets", "decompose", str(folder), "--max-pieces", "4"), "visual.obj", "malformed")
    bare = _pack(tmp_path / "b", visual=False)
    _one_line(e2r_cli("assets", "decompose", str(bare), "--max-pieces", "4"), "has no <visual> .obj/.stl mesh")
    _one_line(e2r_cli("assets", "decompose", "mug", "--max-pieces", "4"), "is a built-in pack", "--out DIR")


def test_decompose_a_pack_by_name_into_another_folder(tmp_path):
    _pack(tmp_path / "mine")
    res = e2r_cli("assets", "decompose", "ell", "--assets", str(tmp_path / "mine"), "--max-pieces", "2", "--out",
                  str(tmp_path / "out"))
    assert res.returncode == 0, res.stderr
    copy = tmp_path / "out" / "objects" / "ell"
    assert f"wrote {copy}/collision.obj" in res.stdout and (copy / "collision.toml").is_file()
    assert len(read_pieces(copy / "collision.obj")) <= 2
    assert "<box" in (tmp_path / "mine" / "objects" / "ell" / "model.urdf").read_text()  # the source is untouched
    res = e2r_cli("assets", "decompose", "ell", "--assets", str(tmp_path / "mine"), "--max-pieces", "2", "--out",
                  str(tmp_path / "out"))
    assert res.returncode == 2 and "already exists" in res.stderr and res.stderr.count("\n") == 1
