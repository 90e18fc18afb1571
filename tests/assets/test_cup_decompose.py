"""The cup decomposition (``e2r assets decompose --method cup``): known answers on a synthetic
cup, determinism, bad input. Real geometry, no simulator needed (the YCB mug's pieces are checked
in PyBullet by tests/physics/test_mug_geometry.py)."""

import numpy as np
import pytest

from e2r.assets.decompose import collision_error, cup_decomposition, cup_frame
from e2r.errors import AssetError


def revolve(profile: np.ndarray, segments: int = 96, centre=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """A closed mesh: the (r, z) polyline ``profile`` (from the axis round to the axis, r = 0 at
    both ends, the solid on its left going from the first point) revolved about the z axis."""
    inner = profile[1:-1]
    ang = 2 * np.pi * np.arange(segments) / segments
    ring = np.array([[centre[0] + r * np.cos(a), centre[1] + r * np.sin(a), z] for r, z in inner for a in ang])
    v = np.vstack([ring, [[centre[0], centre[1], profile[0, 1]], [centre[0], centre[1], profile[-1, 1]]]])
    first, last = len(v) - 2, len(v) - 1
    f = []
    for k in range(segments):
        k1 = (k + 1) % segments
        f.append([first, k1, k])  # the fan at the first axis point
        for i in range(len(inner) - 1):
            a, b = i * segments, (i + 1) * segments
            f += [[a + k, a + k1, b + k1], [a + k, b + k1, b + k]]
        o = (len(inner) - 1) * segments
        f.append([last, o + k, o + k1])
    f = np.array(f)
    # orient outward: the signed volume must be positive
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() < 0:
        f = f[:, ::-1]
    return v, f


def cup(r_in=0.04, r_out=0.042, height=0.08, floor=0.004, segments=96, centre=(0.01, -0.02)):
    zs = np.linspace(floor, height, 6)[1:-1]  # vertices at mid height too, as a scanned mesh has
    prof = np.array([(0, 0), (r_out, 0)] + [(r_out, z) for z in zs] + [(r_out, height), (r_in, height)]
                    + [(r_in, z) for z in zs[::-1]] + [(r_in, floor), (0, floor)], float)
    return revolve(prof, segments, centre)


def test_the_frame_of_a_cup_is_its_axis_and_wall():
    v, f = cup()
    fr = cup_frame(v)
    assert fr.centre == pytest.approx((0.01, -0.02), abs=1e-9)
    assert fr.radius == pytest.approx(0.042, abs=1e-9)
    assert fr.handle is None


@pytest.mark.parametrize("sectors", [6, 8, 12])
def test_the_wall_error_is_the_chord_of_a_sector(sectors):
    """A wall of inner radius r cut into sectors of angle t gains at most r (1 - cos(t / 2)) on its
    inner side; the outer surface and the floor are exact."""
    r_in = 0.04
    v, f = cup(r_in=r_in)
    pieces, _ = cup_decomposition(v, f, sectors=(1, sectors), z_cuts=(0.006,), overlap=0.0)
    assert len(pieces) == 1 + sectors
    e = collision_error((v, f), pieces, samples=6000)
    chord = r_in * (1 - np.cos(np.pi / sectors)) * 1e3
    assert e.visual_to_collision_max_mm < 1e-6  # every piece is the hull of the mesh inside it: nothing is missed
    # the floor piece's top is at the band cut (2 mm above the floor): that and the chord bound the error
    assert chord * 0.9 < e.max_mm <= max(chord, 2.0) + 1e-6


def test_it_is_deterministic_and_finer_sectors_are_closer():
    v, f = cup()
    a, _ = cup_decomposition(v, f, sectors=(1, 6), z_cuts=(0.006,))
    b, _ = cup_decomposition(v, f, sectors=(1, 6), z_cuts=(0.006,))
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    fine, _ = cup_decomposition(v, f, sectors=(1, 12), z_cuts=(0.006,))
    assert collision_error((v, f), fine, samples=4000).max_mm < collision_error((v, f), a, samples=4000).max_mm


def test_one_piece_per_band_is_the_hull_and_fills_the_cup():
    v, f = cup()
    one, _ = cup_decomposition(v, f, sectors=1)
    assert len(one) == 1
    assert collision_error((v, f), one, samples=4000).max_mm > 30  # the cavity is filled


@pytest.mark.parametrize("kw, msg", [
    (dict(sectors=2), "--sectors must be one integer or one per band"),
    (dict(sectors=(1, 6, 6)), "one per band \\(2 bands\\)"),
    (dict(z_cuts=(0.5,)), "--z-cuts must lie inside the mesh's height"),
    (dict(handle_segments=0), "--handle-segments must be an integer >= 1"),
])
def test_bad_settings_are_one_line(kw, msg):
    v, f = cup()
    kw = {"z_cuts": (0.006,), **kw}
    with pytest.raises(AssetError, match=msg) as exc:
        cup_decomposition(v, f, **kw)
    assert "\n" not in str(exc.value)
