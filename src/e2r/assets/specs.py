"""Robots, objects and scenes as data.

A :class:`RobotSpec` or an :class:`ObjectSpec` is a frozen dataclass: a model file plus the numbers
the simulator and the controller need. Nothing here imports pybullet. Units: metres, radians,
seconds, kilograms, newtons (or newton-metres for revolute joints). Quaternions are (x, y, z, w), as
in PyBullet.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from e2r.errors import AssetError

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

PYBULLET_DATA = "pybullet_data"
"""Value of ``root`` meaning "relative to ``pybullet_data.getDataPath()``"."""

ASSETS = "assets"
"""Value of ``root`` meaning "relative to the asset folder" (``assets=DIR``, ``--assets DIR`` or the
``E2R_ASSETS`` environment variable); :func:`e2r.physics.task.make_task` replaces it by the folder's path."""

ASSETS_ENV = "E2R_ASSETS"
"""Environment variable naming the default asset folder."""


@dataclass(frozen=True)
class SimConfig:
    """Physics settings, set explicitly on every world and recorded with every result.

    PyBullet's defaults are dt = 1/240 s and 50 solver iterations; ``deterministic_overlapping_pairs``
    must stay 1 for restoreState to reproduce a rollout bit for bit.
    """

    time_step: float = 1.0 / 240.0
    solver_iterations: int = 50
    deterministic_overlapping_pairs: int = 1
    gravity: Vec3 = (0.0, 0.0, -9.81)
    settle_s: float = 2.0
    """Seconds simulated once per process so that the object comes to rest before the state is saved."""
    rest_speed: float = 5e-3
    """m/s: the object must be slower than this at the end of settling, or the scene is refused."""
    half_way: float = 0.5
    """Fraction of the episode at which the approach descriptors b4, b5 are recorded: control step
    ``int(T * half_way)``. 0.5 is the paper's T/2; qd_grasp records T/4 (``--set half_way=0.25``)."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SceneSpec:
    """The table and where the object stands on it. The floor is a plane at ``floor_z``.

    The table is a fixed box top on four legs; ``top_z`` is the height of its upper face.
    """

    floor_z: float = -1.0
    table_center_xy: tuple[float, float] = (0.0, 0.4)
    table_half_extents: tuple[float, float] = (0.7, 0.7)
    table_thickness: float = 0.2
    top_z: float = -0.2
    leg_half_width: float = 0.1
    table_friction: float = 0.5
    object_xy: tuple[float, float] = (0.0, 0.1)
    """Where the object is spawned on the table (world x, y, metres)."""
    op_space_half_xy: tuple[float, float] = (0.6, 0.6)
    """Operational space for approach coverage: a box centred on ``object_xy`` with these x, y
    half-widths (metres) ..."""
    op_space_height: float = 1.0
    """... from the table top up to this height above it (metres)."""

    def op_space(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) world corners of the operational space (metres, (3,) each), where the
        end-effector positions of successful approaches are binned for approach coverage."""
        x, y = self.object_xy
        hx, hy = self.op_space_half_xy
        lo = np.array([x - hx, y - hy, self.top_z])
        hi = np.array([x + hx, y + hy, self.top_z + self.op_space_height])
        return lo, hi


@dataclass(frozen=True)
class SuccessCriteria:
    """When a rollout counts as a grasp (checked at T, then again after ``hold_s`` of holding)."""

    lift_height: float = 0.02
    """m: the object's centre must be at least this far above its resting height."""
    hold_s: float = 1.0
    """s: the arm is frozen and the gripper kept closed this long after T, then success is re-checked."""
    hand_links: tuple[int, ...] = ()
    """Link ids added to the hand: the links a held object may touch. The hand is always the child
    link of the last arm joint and its descendants (:func:`e2r.physics.base.hand_links`); list
    here a link that moves with the end effector but hangs elsewhere in the model's tree."""


@dataclass(frozen=True)
class ObjectOverride:
    """What a robot changes for one object (e.g. Baxter's finger slot, i.e. its model file).

    ``None`` keeps the robot's own value.
    """

    model: str | None = None
    """Model file (relative to the robot's ``root``) used with this object."""
    object_xy: tuple[float, float] | None = None
    """Where this object is spawned on the table (world x, y, metres), instead of ``scene.object_xy``."""


@dataclass(frozen=True)
class RobotSpec:
    """A fixed-base arm with a gripper.

    ``arm_joints`` are the joints driven by the genome, in genome order; ``held_joints`` are other
    actuated joints held at a constant target (e.g. a redundant wrist). Each gripper joint moves
    linearly from its ``gripper_open`` to its ``gripper_closed`` target during ``closing_s``.
    Episode: ``episode_steps`` control steps of ``sim_steps_per_control`` physics steps each.
    """

    name: str
    model: str
    root: str = PYBULLET_DATA
    """Folder that ``model`` is relative to, or ``"pybullet_data"``."""
    base_position: Vec3 = (0.0, 0.0, 0.0)
    """World position of the base frame named by ``base_frame``."""
    base_orientation: Quat = (0.0, 0.0, 0.0, 1.0)
    base_frame: str = "inertial"
    """``"inertial"``: ``base_position``/``base_orientation`` are the pose of the base inertial frame
    (what ``resetBasePositionAndOrientation`` sets); ``"link"``: the pose of the base link frame
    (what ``loadURDF(basePosition=...)`` sets)."""
    arm_joints: tuple[int, ...] = ()
    arm_lower: tuple[float, ...] = ()
    arm_upper: tuple[float, ...] = ()
    initial_arm: tuple[float, ...] = ()
    arm_force: tuple[float, ...] = ()
    arm_max_velocity: tuple[float, ...] = ()
    held_joints: tuple[tuple[int, float], ...] = ()
    """(joint id, target) pairs held by position control for the whole episode."""
    held_force: float = 100.0
    ee_link: int = -1
    gripper_joints: tuple[int, ...] = ()
    gripper_open: tuple[float, ...] = ()
    gripper_closed: tuple[float, ...] = ()
    gripper_force: tuple[float, ...] = ()
    gripper_max_velocity: float = 2.0
    closing_s: float = 1.0
    grasp_primitives: tuple[tuple[int, ...], ...] = ()
    """Optional closing primitives: for each primitive, the gripper joints that stay open when it
    closes (e.g. the Allegro's ring finger). Used only when ``use_grasp_primitive`` is true."""
    use_grasp_primitive: bool = False
    """Append a primitive gene to the genome (``3 * n_arm + 2`` genes): it picks which of
    ``grasp_primitives`` closes, ``floor((p + 1) / 2 * len(grasp_primitives))``."""
    touch_links: tuple[int, ...] = ()
    self_collision_ignore: tuple[tuple[int, int], ...] = ()
    """Link pairs never reported as self-collisions (parent-child pairs are always ignored)."""
    self_collision_ignore_groups: tuple[tuple[int, ...], ...] = ()
    """Groups of links (e.g. a hand's) whose pairs among themselves are never reported as self-collisions."""
    link_friction: tuple[tuple[int, float], ...] = ()
    """(link id, lateral friction) overrides, e.g. for finger pads."""
    load_flags: tuple[str, ...] = ()
    """Names of pybullet URDF flags (e.g. ``"URDF_USE_SELF_COLLISION"``); ignored for SDF models."""
    episode_steps: int = 500
    sim_steps_per_control: int = 4
    scene: SceneSpec = field(default_factory=SceneSpec)
    success: SuccessCriteria = field(default_factory=SuccessCriteria)
    per_object: tuple[tuple[str, ObjectOverride], ...] = ()
    """(object name, :class:`ObjectOverride`) pairs: per-object model file or object position."""
    description: str = ""

    def __post_init__(self) -> None:
        n = len(self.arm_joints)
        where = f"robot spec {self.name!r}"
        if self.base_frame not in ("inertial", "link"):
            raise AssetError(f"{where}: field 'base_frame' must be 'inertial' or 'link', got {self.base_frame!r}")
        if n == 0:
            raise AssetError(f"{where}: field 'arm_joints' is empty; list the genome's joint ids")
        for fname in ("arm_lower", "arm_upper", "initial_arm", "arm_force", "arm_max_velocity"):
            if len(getattr(self, fname)) != n:
                raise AssetError(
                    f"{where}: field {fname!r} has {len(getattr(self, fname))} values, "
                    f"expected {n} (one per arm joint)"
                )
        for lo, hi, q0, j in zip(self.arm_lower, self.arm_upper, self.initial_arm, self.arm_joints):
            if not lo < hi:
                raise AssetError(f"{where}: joint {j} has arm_lower {lo} >= arm_upper {hi}")
            if not lo <= q0 <= hi:
                raise AssetError(f"{where}: joint {j} initial_arm {q0} is outside [{lo}, {hi}]")
        g = len(self.gripper_joints)
        for fname in ("gripper_open", "gripper_closed", "gripper_force"):
            if len(getattr(self, fname)) != g:
                raise AssetError(
                    f"{where}: field {fname!r} has {len(getattr(self, fname))} values, "
                    f"expected {g} (one per gripper joint)"
                )
        if not self.touch_links:
            raise AssetError(f"{where}: field 'touch_links' is empty; list the gripper's link ids")
        for k, prim in enumerate(self.grasp_primitives):
            extra = sorted(set(prim) - set(self.gripper_joints))
            if extra:
                raise AssetError(f"{where}: field 'grasp_primitives' entry {k} names joints {extra} that are not "
                                 f"gripper joints {list(self.gripper_joints)}")
        if self.use_grasp_primitive and not self.grasp_primitives:
            raise AssetError(f"{where}: field 'use_grasp_primitive' is true but 'grasp_primitives' is empty")
        for obj, override in self.per_object:
            if not isinstance(override, ObjectOverride):
                raise AssetError(f"{where}: field 'per_object' entry {obj!r} is not an ObjectOverride")
        if self.episode_steps < 8 or self.sim_steps_per_control < 1:
            raise AssetError(f"{where}: episode_steps must be >= 8 and sim_steps_per_control >= 1")

    @property
    def n_arm(self) -> int:
        return len(self.arm_joints)

    @property
    def genome_dim(self) -> int:
        """3 way-points of ``n_arm`` genes, plus the closure gene (plus the primitive gene, if used)."""
        return 3 * self.n_arm + 1 + int(self.use_grasp_primitive)

    @property
    def n_primitives(self) -> int:
        """Number of closing primitives the genome chooses from (0: no primitive gene)."""
        return len(self.grasp_primitives) if self.use_grasp_primitive else 0

    def ignored_pairs(self) -> set[tuple[int, int]]:
        """Every (a, b), a < b, link pair excluded from self-collision checks by the spec."""
        pairs = {tuple(sorted(p)) for p in self.self_collision_ignore}
        for group in self.self_collision_ignore_groups:
            pairs |= {(a, b) for a in group for b in group if a < b}
        return pairs

    def for_object(self, object_name: str) -> "RobotSpec":
        """This robot as set up for ``object_name``: its ``per_object`` override applied (idempotent)."""
        override = dict(self.per_object).get(object_name)
        if override is None:
            return self
        changes: dict = {}
        if override.model is not None:
            changes["model"] = override.model
        if override.object_xy is not None:
            changes["scene"] = dataclasses.replace(self.scene, object_xy=tuple(override.object_xy))
        return dataclasses.replace(self, **changes) if changes else self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class ObjectSpec:
    """A single rigid object standing on the table.

    ``mass`` (kg) overrides the model's; ``inertia_diagonal`` (kg m^2) too. When the mass is
    overridden and the inertia is not, the model's inertia is scaled by the mass ratio.
    """

    name: str
    model: str
    root: str = PYBULLET_DATA
    mass: float | None = None
    inertia_diagonal: Vec3 | None = None
    lateral_friction: float = 1.0
    spinning_friction: float = 0.001
    rolling_friction: float = 0.0001
    yaw: float = 0.0
    """Rotation about z at spawn (radians)."""
    spawn_height: float = 0.005
    """m above the table top where the model frame is placed before settling."""
    global_scaling: float = 1.0
    use_inertia_from_file: bool = False
    description: str = ""

    def __post_init__(self) -> None:
        where = f"object spec {self.name!r}"
        if self.mass is not None and not (self.mass > 0 and math.isfinite(self.mass)):
            raise AssetError(f"{where}: field 'mass' must be a positive number of kg, got {self.mass}")
        if self.lateral_friction < 0:
            raise AssetError(f"{where}: field 'lateral_friction' must be >= 0")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def asset_folders(assets: str | os.PathLike | list | tuple | None = None) -> list[Path]:
    """The asset folders to search, in order: ``assets`` if given (a folder, a list of folders, or a
    string of folders separated by ``os.pathsep``, ``:`` on Linux), else ``$E2R_ASSETS`` (same
    syntax), else none. Raises AssetError for an entry that is not a folder."""
    if assets is None:
        assets = os.environ.get(ASSETS_ENV) or None
        origin = f"${ASSETS_ENV} entry"
    else:
        origin = "the asset folder"
    if assets is None:
        return []
    if isinstance(assets, (str, os.PathLike)):
        entries = [e for e in str(os.fspath(assets)).split(os.pathsep) if e] if isinstance(assets, str) else [assets]
    else:
        entries = list(assets)
    out: list[Path] = []
    for entry in entries:
        path = Path(entry).expanduser()
        if not path.is_dir():
            raise AssetError(f"{origin} {str(path)!r} is not a folder (it should hold robots/<name>/ and objects/<name>/)")
        if path.resolve() not in out:
            out.append(path.resolve())
    return out


def resolve_model(root: str, model: str, assets: str | os.PathLike | list | tuple | None = None) -> Path:
    """Absolute path of a model file.

    ``root`` is a folder, ``"pybullet_data"``, or ``"assets"`` (the first of the asset folders
    ``assets`` (else ``$E2R_ASSETS``) that holds ``model``). Raises AssetError if the file is missing.
    """
    if root == PYBULLET_DATA:
        import pybullet_data  # data-only package, no simulator import

        base = Path(pybullet_data.getDataPath())
    elif root == ASSETS:
        folders = asset_folders(assets)
        if not folders:
            raise AssetError(f"model {model!r} is in the asset folder, and none is set: pass --assets DIR "
                             f"(Python: assets=DIR) or set {ASSETS_ENV}")
        hits = [f for f in folders if (f / model).is_file()]
        if not hits:
            raise AssetError(f"model file not found: {model} in the asset folder(s) {', '.join(map(str, folders))} "
                             f"(looked for {folders[0] / model}; check the spec's 'root' and 'model' fields)")
        base = hits[0]
    else:
        base = Path(root)
    path = Path(model) if Path(model).is_absolute() else base / model
    if not path.is_file():
        raise AssetError(f"model file not found: {path} (check the spec's 'root' and 'model' fields)")
    return path
