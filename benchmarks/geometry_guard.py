"""Outcome guard for a deliberate change of an object's collision geometry: statistics, not bits.

    python benchmarks/geometry_guard.py run --geometry old --out /tmp/guard   # the geometry at --old-rev
    python benchmarks/geometry_guard.py run --geometry new --out /tmp/guard   # the working tree's
    python benchmarks/geometry_guard.py compare --out /tmp/guard

``run`` rolls out N uniform random genomes (default 300, seed 0: the same genomes for both
geometries) for every robot on the object (default: the YCB mug) and stores, per rollout, whether
it was valid, touched the object, succeeded, and whether the object moved (its centre of mass at T
more than ``--moved-mm`` from where it rested, default 10 mm). The old geometry is the object's
pack as committed at ``--old-rev`` (read with ``git show``), given to e2r as a user pack that
overrides the built-in one; the new one is the built-in pack of the working tree.

``compare`` prints, per robot, the touch rate and the object-moved rate of both geometries with
95 % Wilson intervals, the 95 % Newcombe interval of the difference, and the verdict: the change is
accepted when, for every robot, both rates' intervals overlap and the difference interval contains
0. It also counts the rollouts whose flag flipped (same genome, other outcome).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
ROBOTS = ("kuka_claw", "baxter_2f", "kuka_allegro")
PACK_FILES = ("object.toml", "model.urdf", "collision.obj", "visual.obj")


def old_pack(rev: str, obj: str, dest: Path) -> Path:
    """An asset folder in ``dest`` holding the object's pack as committed at ``rev``."""
    src = f"src/e2r/packs/objects/{obj}"
    folder = dest / "objects" / obj
    folder.mkdir(parents=True, exist_ok=True)
    names = subprocess.run(["git", "-C", str(REPO), "ls-tree", "--name-only", f"{rev}:{src}"], check=True,
                           capture_output=True, text=True).stdout.split()
    for name in names:
        data = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:{src}/{name}"], check=True, capture_output=True).stdout
        (folder / name).write_bytes(data)
    return dest


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of the proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def newcombe(k1: int, n1: int, k2: int, n2: int) -> tuple[float, float]:
    """95 % Newcombe (hybrid Wilson) interval of p2 - p1 (independent samples)."""
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson(k1, n1)
    l2, u2 = wilson(k2, n2)
    d = p2 - p1
    return (d - np.sqrt((p2 - l2) ** 2 + (u1 - p1) ** 2), d + np.sqrt((u2 - p2) ** 2 + (p1 - l1) ** 2))


def run(args) -> None:
    from e2r import make_task

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        assets = str(old_pack(args.old_rev, args.object, Path(tmp))) if args.geometry == "old" else None
        for robot in args.robot or ROBOTS:
            k, m = (int(x) for x in args.part.split("/"))
            suffix = "" if m == 1 else f"_part{k}of{m}"
            path = out / f"{args.geometry}_{robot}_{args.object}{suffix}.npz"
            if path.exists() or (out / f"{args.geometry}_{robot}_{args.object}.npz").exists():
                print(f"{path} exists, kept", flush=True)
                continue
            task = make_task(robot, args.object, assets=assets)
            genomes = np.random.default_rng(args.seed).uniform(-1.0, 1.0, (args.n, task.genome_dim))
            lo, hi = k * args.n // m, (k + 1) * args.n // m  # this part's genomes (the same draws as one process)
            genomes = genomes[lo:hi]
            t0 = time.process_time()
            rest = np.array(task.world.info.rest_position)
            parts = [task.evaluate(genomes[i:i + 25]) for i in range(0, len(genomes), 25)]
            from e2r.outcome import Outcomes

            o = Outcomes.concatenate(parts)
            disp = np.linalg.norm(np.nan_to_num(o.b1 - rest, nan=0.0), axis=1)
            moved = o.valid & (disp > args.moved_mm / 1e3)
            np.savez(path, valid=o.valid, touched=o.touched, success=o.success, moved=moved, displacement=disp,
                     t_touch=o.t_touch, digest=np.array(task.assets_digest()), cpu_s=np.array(time.process_time() - t0))
            print(f"{args.geometry} {robot} {args.object}{suffix}: {int(o.touched.sum())}/{len(genomes)} touched, {int(moved.sum())} moved, "
                  f"{int(o.success.sum())} successes, {int(o.valid.sum())} valid; {time.process_time() - t0:.0f} CPU s; "
                  f"digest {task.assets_digest()}", flush=True)
            task.close()


def load(out: Path, geometry: str, robot: str, obj: str) -> dict:
    """The stored flags of one geometry and robot: the whole file, or its parts concatenated."""
    whole = out / f"{geometry}_{robot}_{obj}.npz"
    if whole.exists():
        return dict(np.load(whole))
    parts = sorted(out.glob(f"{geometry}_{robot}_{obj}_part*of*.npz"), key=lambda p: int(p.stem.split("_part")[1].split("of")[0]))
    if not parts or len(parts) != int(parts[0].stem.split("of")[-1]):
        raise FileNotFoundError(2, "missing", str(whole))
    ds = [dict(np.load(p)) for p in parts]
    d = {k: np.concatenate([x[k] for x in ds]) for k in ("valid", "touched", "success", "moved", "displacement", "t_touch")}
    d["digest"], d["cpu_s"] = ds[0]["digest"], np.array(sum(float(x["cpu_s"]) for x in ds))
    return d


def compare(args) -> int:
    out = Path(args.out)
    rows, ok = [], True
    for robot in args.robot or ROBOTS:
        try:
            a = load(out, "old", robot, args.object)
            b = load(out, "new", robot, args.object)
        except FileNotFoundError as exc:
            print(f"missing: {exc.filename}")
            ok = False
            continue
        n = len(a["valid"])
        for flag in ("touched", "moved", "success"):
            k1, k2 = int(a[flag].sum()), int(b[flag].sum())
            ci1, ci2, cid = wilson(k1, n), wilson(k2, n), newcombe(k1, n, k2, n)
            overlap = ci1[0] <= ci2[1] and ci2[0] <= ci1[1]
            agree = overlap and cid[0] <= 0 <= cid[1]
            if flag != "success":
                ok &= agree
            flips = int((a[flag] != b[flag]).sum())
            rows.append((robot, flag, n, k1, ci1, k2, ci2, cid, flips, agree,
                         str(a["digest"]), str(b["digest"])))
    print("| robot | rate | n | old | old 95 % CI | new | new 95 % CI | new - old, 95 % CI | flipped | agree |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for robot, flag, n, k1, ci1, k2, ci2, cid, flips, agree, _, _ in rows:
        print(f"| {robot} | {flag} | {n} | {k1 / n:.3f} | [{ci1[0]:.3f}, {ci1[1]:.3f}] | {k2 / n:.3f} | "
              f"[{ci2[0]:.3f}, {ci2[1]:.3f}] | [{cid[0]:+.3f}, {cid[1]:+.3f}] | {flips} | {'yes' if agree else 'NO'} |")
    if rows:
        print(f"\nassets digests: old {rows[0][10]}, new {rows[0][11]} (robot {rows[0][0]})")
    print("verdict (touched and moved agree for every robot):", "ACCEPTED" if ok else "REJECTED")
    return 0 if ok else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("run", "compare"))
    ap.add_argument("--geometry", choices=("old", "new"), default="new")
    ap.add_argument("--old-rev", default="1be0308", help="git revision holding the old pack (default: before issue 11's "
                                                         "re-derivation)")
    ap.add_argument("--object", default="mug")
    ap.add_argument("--robot", action="append", help=f"robots (default {', '.join(ROBOTS)})")
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--moved-mm", type=float, default=10.0)
    ap.add_argument("--part", default="0/1", help="K/M: roll out only the K-th of M slices of the "
                                                                        "genomes (several processes), e.g. 0/3")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    if args.what == "run":
        run(args)
        return 0
    return compare(args)


if __name__ == "__main__":
    sys.exit(main())
