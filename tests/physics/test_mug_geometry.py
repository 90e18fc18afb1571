"""The YCB mug's collision geometry keeps what a grasp needs: a hollow cup and an open handle.

Real PyBullet: the mug's URDF (its collision pieces) on a plane; a 1 cm sphere dropped into the cup,
rays along the handle's hole. Also the recorded piece count and error (collision.toml). Any
re-derived mug (``e2r assets decompose``) must pass these; run them on a candidate pack with
``E2R_ASSETS=DIR pytest tests/physics/test_mug_geometry.py -k "sphere or handle"`` (a user pack named
mug overrides the built-in one).
"""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from e2r._pybullet import pb
from e2r.assets.registry import get_object

pytestmark = pytest.mark.sim

MUG = Path(get_object("mug").root)


@pytest.fixture(scope="module")
def mug_world():
    cid = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=cid)
    pb.setPhysicsEngineParameter(fixedTimeStep=1 / 240, numSolverIterations=50, physicsClientId=cid)
    plane = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[1, 1, 0.05], physicsClientId=cid),
                               basePosition=[0, 0, -0.05], physicsClientId=cid)
    mug = pb.loadURDF(str(MUG / "model.urdf"), [0, 0, 0], useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                      physicsClientId=cid)
    lo, hi = pb.getAABB(mug, -1, physicsClientId=cid)
    yield cid, plane, mug, np.array(lo), np.array(hi)
    pb.disconnect(cid)


def _rays(cid, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Hit fraction of each ray (1.0 = no hit), (n,)."""
    out = []
    for i in range(0, len(start), 1000):
        out += [r[2] if r[0] >= 0 else 1.0 for r in pb.rayTestBatch(start[i:i + 1000].tolist(), end[i:i + 1000].tolist(),
                                                                       physicsClientId=cid)]
    return np.array(out)


def _cavity(cid, lo, hi) -> tuple[float, float, float]:
    """(x, y, z) of the lowest point reached by vertical rays from above the rim: the cup's inner bottom."""
    xs, ys = np.linspace(lo[0], hi[0], 60), np.linspace(lo[1], hi[1], 60)
    gx, gy = np.meshgrid(xs, ys)
    start = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, hi[2] + 0.02)], 1)
    end = start.copy()
    end[:, 2] = lo[2] + 0.001  # stop just above the base: a ray that misses the mug is not "deep"
    frac = _rays(cid, start, end)
    hit = frac < 1.0
    z = start[:, 2] + frac * (end[:, 2] - start[:, 2])
    z[~hit] = np.inf
    i = int(np.argmin(z))
    # the centre of the cavity: the mean of the rays that reach within 3 mm of the deepest one
    deep = z < z[i] + 0.003
    return float(start[deep, 0].mean()), float(start[deep, 1].mean()), float(z[i])


def test_a_small_sphere_dropped_into_the_cup_rests_inside_below_the_rim(mug_world):
    cid, _, mug, lo, hi = mug_world
    x, y, z_bottom = _cavity(cid, lo, hi)
    rim = hi[2]
    assert z_bottom < lo[2] + 0.25 * (rim - lo[2]), "no cavity: vertical rays stop near the rim"
    r = 0.01
    ball = pb.createMultiBody(0.01, pb.createCollisionShape(pb.GEOM_SPHERE, radius=r, physicsClientId=cid),
                              basePosition=[x, y, rim + 0.03], physicsClientId=cid)
    try:
        for _ in range(480):
            pb.stepSimulation(physicsClientId=cid)
        pos = np.array(pb.getBasePositionAndOrientation(ball, physicsClientId=cid)[0])
        speed = np.linalg.norm(pb.getBaseVelocity(ball, physicsClientId=cid)[0])
    finally:
        pb.removeBody(ball, physicsClientId=cid)
    assert speed < 0.02
    assert pos[2] + r < rim - 0.02, f"the sphere rests at z = {pos[2]:.3f} m, not inside the cup (rim {rim:.3f} m)"
    assert pos[2] - r > lo[2], "the sphere fell through the bottom"
    assert np.hypot(pos[0] - x, pos[1] - y) < 0.04  # inside the cup's radius


def test_the_handle_hole_stays_open(mug_world):
    """Rays along y through the handle (at +x): some rays through the hole miss every piece while
    the handle bars around them (outer bar at larger x, top and bottom bars) are hit: a hole. A
    3 x 3 bundle of rays 1.5 mm apart (a ~3 mm thin capsule) passes through it."""
    cid, _, mug, lo, hi = mug_world
    step = 0.0015
    xs = np.arange(lo[0], hi[0], step)
    zs = np.arange(lo[2], hi[2], step)
    gx, gz = np.meshgrid(xs, zs, indexing="ij")
    start = np.stack([gx.ravel(), np.full(gx.size, lo[1] - 0.02), gz.ravel()], 1)
    end = start.copy()
    end[:, 1] = hi[1] + 0.02
    hit = (_rays(cid, start, end) < 1.0).reshape(gx.shape)
    open_ = []
    for i in range(1, len(xs) - 1):
        for j in range(1, len(zs) - 1):
            if hit[i - 1:i + 2, j - 1:j + 2].any():
                continue  # the 3 x 3 bundle around (i, j) must miss
            right = hit[i + 1:, j].any()  # the handle's outer bar
            left = hit[:i, j].any()  # the cup's body
            above, below = hit[i, j + 1:].any(), hit[i, :j].any()
            if right and left and above and below:
                open_.append((xs[i], zs[j]))
    assert open_, "no ray bundle passes through the handle: the hole is closed"
    x = np.array([p[0] for p in open_])
    assert x.min() > 0.02  # the hole is on the handle's side (+x), not a gap in the cup


def test_the_pack_records_its_decomposition_and_error():
    rec = tomllib.loads((MUG / "collision.toml").read_text())
    text = (MUG / "collision.obj").read_text()
    assert rec["pieces"] == text.count("\no ") + text.startswith("o ")
    assert f"{rec['pieces']} convex pieces" in get_object("mug").description
    # issue 11's bound: within 2 mm on average and 5 mm everywhere, with fewer pieces than V-HACD's 57
    assert rec["decomposer"] == "cup" and rec["pieces"] < 57
    assert rec["error"]["mean_mm"] <= 2.0 and rec["error"]["max_mm"] <= 5.0


def test_the_mug_pack_is_reproduced_by_its_recorded_settings(tmp_path):
    """``e2r assets decompose mug --method cup`` with the settings in collision.toml writes the
    shipped collision.obj and collision.toml again."""
    from e2r.assets.decompose import decompose_pack
    import shutil

    rec = tomllib.loads((MUG / "collision.toml").read_text())
    folder = tmp_path / "objects" / "mug"
    shutil.copytree(MUG, folder)
    cup = {k: (tuple(rec[k]) if isinstance(rec[k], list) else rec[k])
           for k in ("sectors", "z_cuts", "handle_segments", "handle_tolerance", "phase", "handle_margin", "overlap")}
    decompose_pack(folder, None, method="cup", cup=cup, inertia_axes="object")
    assert (folder / "collision.obj").read_text() == (MUG / "collision.obj").read_text()
    assert (folder / "collision.toml").read_text() == (MUG / "collision.toml").read_text()
    assert (folder / "model.urdf").read_text() == (MUG / "model.urdf").read_text()


def test_every_builtin_ycb_pack_records_a_reproducible_error():
    from e2r.assets.decompose import collision_error
    from e2r.assets.meshes import read_mesh, read_pieces

    for name in ("apple", "chips_can", "gelatin_box", "mug", "power_drill"):
        folder = Path(get_object(name).root)
        rec = tomllib.loads((folder / "collision.toml").read_text())
        assert rec["pieces"] == len(read_pieces(folder / "collision.obj")), name
    folder = Path(get_object("gelatin_box").root)  # the cheapest to re-measure
    rec = tomllib.loads((folder / "collision.toml").read_text())
    e = collision_error(read_mesh(folder / "visual.obj"), read_pieces(folder / "collision.obj"),
                        samples=rec["error"]["samples"], seed=rec["error"]["seed"])
    assert e.to_dict() == rec["error"]
