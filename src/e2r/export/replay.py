"""``e2r replay``: re-evaluate a stored success of a run and show it (an animated GIF, or a GUI window).

The run directory's ``config.json`` names the robot and the object, its ``repertoire.npz`` holds
the genomes (see :mod:`e2r.runs.repertoire`). The replay is a fresh rollout of the stored genome; it
*reproduces* the success when the object is still held at the end and the first touch happens at
the stored control step. Rendering reads the scene between control steps and never steps it, so
the outcome with and without ``gif`` is the same.

>>> replay("runs/my_run", 0, gif="grasp.gif")  # doctest: +SKIP
{'index': 0, 'success': True, 't_touch': 219, 'stored_t_touch': 219, 'reproduced': True, 'gif': 'grasp.gif', 'frames': 71}
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from e2r.errors import E2RError
from e2r.runs.rundir import check_same_system, read_run, recorded_task, same_system_siblings, warn_if_other_system

CAMERA_DISTANCE = 1.0
"""m: camera distance from the point it looks at (see ``CAMERA_LIFT``)."""
CAMERA_YAW = 50.0
"""Degrees: camera yaw about the vertical axis (pybullet's convention; 90 is a side view with the robot on
the left; 50 looks at the object from the front-side, so that the gripper does not hide the lifted object)."""
CAMERA_PITCH = -22.0
"""Degrees: camera pitch (negative looks down)."""
CAMERA_LIFT = 0.15
"""m: the camera looks at this height above the object's resting position (the object and its lift)."""
CAMERA_FOV = 50.0
"""Degrees: vertical field of view."""
DEFAULT_SIZE = (480, 382)
"""GIF size in pixels (width, height)."""
CAPTION_PX = 22
"""Height of the caption band under each GIF frame (pixels)."""
LAST_FRAME_MS = 1000
"""How long the GIF shows its last frame (ms)."""


def _pil():
    try:
        from PIL import Image
    except ImportError:
        raise E2RError("writing a GIF needs Pillow: install the viz extra: pip install 'e2r[viz]'") from None
    return Image


class _Camera:
    """A fixed camera on the object's resting position, rendering with the CPU tiny renderer."""

    def __init__(self, world, size: tuple[int, int]) -> None:
        from e2r._pybullet import pb

        self.pb, self.cid = pb, world.cid
        self.width, self.height = size
        x, y, z = world.info.rest_position
        self.target = (x, y, z + CAMERA_LIFT)
        self.view = pb.computeViewMatrixFromYawPitchRoll(self.target, CAMERA_DISTANCE, CAMERA_YAW, CAMERA_PITCH, 0.0, 2)
        self.proj = pb.computeProjectionMatrixFOV(CAMERA_FOV, self.width / self.height, 0.05, 10.0)

    def frame(self) -> np.ndarray:
        """(height, width, 3) uint8 RGB image of the scene now."""
        pb = self.pb
        w, h, rgba, _, _ = pb.getCameraImage(self.width, self.height, self.view, self.proj,
                                             renderer=pb.ER_TINY_RENDERER, flags=pb.ER_NO_SEGMENTATION_MASK,
                                             physicsClientId=self.cid)
        return np.asarray(rgba, np.uint8).reshape(h, w, 4)[:, :, :3].copy()


def _captioned(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame`` (h, w, 3) with a white band of :data:`CAPTION_PX` pixels and ``text`` under it."""
    Image = _pil()
    from PIL import ImageDraw, ImageFont

    h, w = frame.shape[:2]
    img = Image.new("RGB", (w, h + CAPTION_PX), (255, 255, 255))
    img.paste(Image.fromarray(frame), (0, 0))
    try:
        font = ImageFont.load_default(size=max(10, CAPTION_PX - 8))
    except TypeError:  # Pillow < 10.1: a fixed-size bitmap font
        font = ImageFont.load_default()
    ImageDraw.Draw(img).text((6, h + 3), text, fill=(20, 20, 20), font=font)
    return np.asarray(img)


def _write_gif(path: Path, frames: list[np.ndarray], frame_ms: int, captions: list[str] | None = None) -> None:
    Image = _pil()
    if captions is not None:
        frames = [_captioned(f, c) for f, c in zip(frames, captions)]
    images = [Image.fromarray(f).quantize(colors=128) for f in frames]
    durations = [frame_ms] * (len(images) - 1) + [max(frame_ms, LAST_FRAME_MS)]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0,
                   optimize=True, disposal=1)
    tmp.replace(path)


def _has_display() -> bool:
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def replay(run_dir: str | os.PathLike, index: int = 0, gif: str | os.PathLike | None = None, gui: bool = False,
           every: int = 8, size: tuple[int, int] = DEFAULT_SIZE, assets=None, sim: str | None = None,
           anyway: bool = False) -> dict:
    """Re-evaluate success ``index`` of the run in ``run_dir``; optionally render it.

    ``gif``: write an animated GIF there (headless), one frame every ``every`` control steps, of
    ``size`` (width, height) pixels, whose bottom :data:`CAPTION_PX` rows are a caption (robot,
    object, success, t_touch, time; left out below 66 pixels of height). ``gui``: replay in a pybullet window in real time (needs a
    display). ``assets``: asset folder(s), as for :func:`e2r.make_task`. ``sim``: physics backend
    (default: the run's own); a MuJoCo replay is drawn by mirroring its state into a PyBullet scene
    at every frame (same models, same camera). A run recorded on another simulated system (physics
    revision, backend version or assets digest: :func:`e2r.runs.rundir.check_same_system`) is
    refused (E2RError) unless ``anyway``: then it is re-simulated on today's system, with a warning
    line; another backend asked for with ``sim`` is a warning only. Returns ``{"index",
    "success", "t_touch", "stored_t_touch", "reproduced", "gif", "frames"}``; ``reproduced`` is
    True when the replay still succeeds with the stored t_touch. Raises E2RError on a missing or
    corrupt run, an empty repertoire or an index out of range.
    """
    from e2r.runs.repertoire import load_repertoire
    from e2r.physics.task import make_task

    d = Path(run_dir)
    rec = read_run(d)
    robot, obj, backend = rec.robot, rec.object, sim or rec.backend
    rep = load_repertoire(d)
    n = len(rep)
    try:
        genomes, stored_touch = rep.genome, rep.t_touch
    except AttributeError as exc:
        raise E2RError(f"the repertoire in {d} is corrupt (no '{exc}' array)") from None
    if n == 0 or len(genomes) == 0:
        raise E2RError(f"the repertoire in {d} is empty: the run found no successful grasp to replay")
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < min(n, len(genomes)):
        raise E2RError(f"success index {index} is out of range: the repertoire in {d} holds {n} success(es) "
                       f"(index 0..{n - 1})")
    index = int(index)
    if int(every) < 1:
        raise E2RError(f"every must be >= 1 control step, got {every}")
    width, height = (int(v) for v in size)
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise E2RError(f"image size must be 16..4096 pixels a side, got {width}x{height}")
    if gui and not _has_display():
        raise E2RError("no display for --gui; use --gif FILE to render headless")
    if gif is not None:
        _pil()  # fail before simulating when Pillow is missing
    task = make_task(robot, obj, assets=assets, sim=backend)
    now = task.describe()
    if anyway or backend != rec.backend:
        warn_if_other_system(d, now, "the grasp is")
    else:
        _refuse_other_system(d, now)
    genome = genomes[index]
    if genome.shape != (task.genome_dim,):
        raise E2RError(f"the repertoire in {d} holds genomes of shape {genome.shape}, but {robot} takes "
                       f"{task.genome_dim} genes: it belongs to another robot or e2r version")
    view = None
    if gui:
        from e2r._pybullet import pb
        from e2r.physics.pybullet import PyBulletWorld as World

        view = World(task.robot, task.object, task.sim, connection_mode=pb.GUI)
    world = view if gui and backend == "pybullet" else task.world
    if backend != "pybullet" and gif is not None and view is None:
        from e2r.export.trajectory import drawing_world

        view = drawing_world(world)
    try:
        caption = height >= 3 * CAPTION_PX  # the caption band is part of the GIF's height
        render_size = (width, height - CAPTION_PX) if caption else (width, height)
        out, frames, steps = _replay_in(world, genome, gif is not None, gui, int(every), render_size,
                                        view=None if view is world else view)
    finally:
        if view is not None:
            view.close()
        task.close()
    t_touch, stored = int(out.t_touch[0]), int(stored_touch[index])
    success = bool(out.success[0])
    if gif is not None:
        control_ms = 1000.0 * task.sim.time_step * task.robot.sim_steps_per_control
        head = (f"{robot} + {obj}, success {index}: {'grasped' if success else 'NOT grasped on replay'}, "
                f"t_touch {t_touch}")
        captions = [f"{head}   t = {t * control_ms / 1000:.2f} s" for t in steps] if caption else None
        _write_gif(Path(gif), frames, max(20, int(round(every * control_ms))), captions)
    return {
        "index": index,
        "success": success,
        "t_touch": t_touch,
        "stored_t_touch": stored,
        "reproduced": success and t_touch == stored,
        "gif": None if gif is None else str(gif),
        "frames": len(frames),
    }


def _refuse_other_system(d: Path, now: dict) -> None:
    """One E2RError line when run ``d`` was recorded on another simulated system than ``now``: which
    runs do replay (those made on this system; in a campaign, the cells that were), and --anyway."""
    then = recorded_task(d)
    siblings = same_system_siblings(d, now)
    if siblings is None:
        which = "replay a run made with this e2r"
    else:
        same, total = siblings
        pair = f"{now.get('robot', {}).get('name', '?')} + {now.get('object', {}).get('name', '?')}"
        if same:
            shown = ", ".join(same[:4]) + (f" and {len(same) - 4} more" if len(same) > 4 else "")
            which = f"replay a run recorded on this system (of this campaign's {total} {pair} runs: {shown})"
        else:
            which = (f"none of this campaign's {total} {pair} runs was recorded on this system; replay a run made "
                     "with this e2r")
    check_same_system(d, then, now, f"{which}, or pass --anyway to re-simulate the grasp on today's system (it may "
                                    "not reproduce)", release="replay it")


def _replay_in(world, genome: np.ndarray, render: bool, gui: bool, every: int, size: tuple[int, int], view=None):
    """Roll ``genome`` out in ``world``: the outcome, the frames taken every ``every`` steps and
    their control steps. ``view``: a PyBullet world that draws a MuJoCo ``world`` (its state
    mirrored at every frame)."""
    frames: list[np.ndarray] = []
    steps: list[int] = []
    shown = view if view is not None else world
    camera = _Camera(shown, size) if render else None
    control_dt = world.sim.time_step * world.robot_spec.sim_steps_per_control
    last = [-1]

    def on_render(t: int) -> None:
        last[0] = t
        if view is not None and (gui or t % every == 0):
            world.mirror_into(view)
        if t % every == 0:
            frames.append(camera.frame())
            steps.append(t)

    if gui:
        from e2r._pybullet import pb

        pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=shown.cid)
        x, y, z = shown.info.rest_position
        pb.resetDebugVisualizerCamera(CAMERA_DISTANCE, CAMERA_YAW, CAMERA_PITCH, [x, y, z + CAMERA_LIFT],
                                      physicsClientId=shown.cid)
        start = time.perf_counter()

        def on_step(t: int) -> None:
            if render:
                on_render(t)
            elif view is not None:
                world.mirror_into(view)
            wait = start + (t + 1) * control_dt - time.perf_counter()  # real time
            if wait > 0:
                time.sleep(wait)
    else:
        on_step = on_render if render else None
    out = world.rollout_one(genome, on_step=on_step)
    if render and last[0] >= 0 and last[0] % every != 0:
        if view is not None:
            world.mirror_into(view)
        frames.append(camera.frame())  # the last step (the end of the hold, or of the episode)
        steps.append(last[0])
    if gui:
        time.sleep(1.0)  # show the final pose before the window closes
    return out, frames, steps


# ------------------------------------------------------------------------------------------------
# command line (registered by e2r.cli)
def _parse_size(text: str, option: str = "--size") -> tuple[int, int]:
    try:
        w, h = text.lower().split("x")
        return int(w), int(h)
    except ValueError:
        raise E2RError(f"{option} expects WIDTHxHEIGHT (e.g. 320x240), got {text!r}") from None


def add_replay_parser(sub) -> None:
    """Add the ``replay`` subcommand to the CLI's subparsers ``sub``."""
    rp = sub.add_parser("replay", help="re-evaluate a stored success of a run and render it (GIF or GUI)",
                        description="Re-run success I of the repertoire in DIR, check that it still succeeds with "
                                    "the stored t_touch, and render it: --gif FILE (headless) or --gui (a window). "
                                    "Prints one JSON line; exit status 0 when reproduced, 1 otherwise. A run recorded on another "
                                    "simulated system (physics revision, backend version, assets) is refused (exit 2) "
                                    "unless --anyway.")
    rp.add_argument("dir", metavar="DIR", help="run directory (with config.json and repertoire.npz)")
    rp.add_argument("--index", type=int, default=0, metavar="I", help="success to replay (0-based, default 0)")
    rp.add_argument("--gif", metavar="FILE", default=None, help="write an animated GIF of the replay (headless)")
    rp.add_argument("--gui", action="store_true", help="replay in real time in a pybullet window (needs a display)")
    rp.add_argument("--every", type=int, default=8, metavar="N", help="GIF frame every N control steps (default 8)")
    rp.add_argument("--size", default=f"{DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}", metavar="WxH",
                    help=f"GIF size in pixels, caption band included (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})")
    rp.add_argument("--sim", choices=["pybullet", "mujoco"], default=None,
                    help="physics backend (default: the run's own)")
    rp.add_argument("--assets", default=None,
                    help="asset folder(s) with model files and packs, ':'-separated (default: $E2R_ASSETS)")
    rp.add_argument("--anyway", action="store_true",
                    help="re-simulate a run recorded on another simulated system (physics revision, backend "
                         "version, assets) on today's, where it may not reproduce (default: refused)")
    rp.set_defaults(func=_cmd_replay)


def _cmd_replay(args: argparse.Namespace) -> int:
    if args.assets is not None:
        from e2r.assets.specs import ASSETS_ENV, asset_folders

        os.environ[ASSETS_ENV] = os.pathsep.join(str(f) for f in asset_folders(args.assets))
    result = replay(args.dir, args.index, gif=args.gif, gui=args.gui, every=args.every, size=_parse_size(args.size),
                    sim=args.sim, anyway=args.anyway)
    print(json.dumps(result), flush=True)
    return 0 if result["reproduced"] else 1
