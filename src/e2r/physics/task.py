"""A grasping task: a robot, an object, physics settings and a backend (PyBullet or MuJoCo)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from e2r.physics.base import SUCCESS_RULE
from e2r.physics.controller import controller_for
from e2r.errors import E2RError
from e2r.outcome import Outcomes
from e2r.physics import DEFAULT_BACKEND, check_backend, make_world
from e2r.assets.registry import bind_assets, get_object, get_robot
from e2r.assets.specs import ObjectSpec, RobotSpec, SimConfig, asset_folders, resolve_model


@dataclass
class GraspTask:
    """Pure data (picklable) plus a lazily built world of ``backend`` for this process
    (:class:`e2r.physics.pybullet.PyBulletWorld` or :class:`e2r.physics.mujoco.MuJoCoWorld`).

    >>> task = make_task("kuka_claw", "pb_mug")
    >>> out = task.evaluate(np.zeros((2, task.genome_dim)))
    """

    robot: RobotSpec
    object: ObjectSpec
    sim: SimConfig = field(default_factory=SimConfig)
    backend: str = DEFAULT_BACKEND
    """Physics backend: ``"pybullet"`` (default) or ``"mujoco"``."""

    def __post_init__(self) -> None:
        check_backend(self.backend)
        self.controller = controller_for(self.robot, self.sim)
        self._world = None
        self._pid = None

    @property
    def genome_dim(self) -> int:
        return self.controller.genome_dim

    @property
    def episode_steps(self) -> int:
        return self.controller.T

    @property
    def world(self):
        """The process's world, built (and settled) on first use; rebuilt after a fork."""
        if self._world is None or self._pid != os.getpid():
            self._world = make_world(self.robot, self.object, self.sim, backend=self.backend)
            self._pid = os.getpid()
        return self._world

    def evaluate(self, genomes: np.ndarray, perturbations: list | None = None) -> Outcomes:
        """Roll out a (n, genome_dim) batch in [-1, 1] (clipped); returns the outcome batch.

        ``perturbations``: one :class:`e2r.physics.perturb.Perturbation` (or None) per genome, applied after
        the restore; the result is then an :class:`e2r.physics.perturb.PerturbedOutcomes` recording them.
        """
        g = self.controller.check(genomes)
        return self.world.evaluate(g, perturbations)

    def describe(self) -> dict:
        """JSON-ready description: specs, physics settings, backend, timing and library versions."""
        from e2r._pybullet import pb

        return {
            "backend": self.backend,
            "backend_version": backend_version(self.backend),
            "physics_revision": physics_revision(self.backend),
            "success_rule": SUCCESS_RULE,
            "robot": self.robot.to_dict(),
            "object": self.object.to_dict(),
            "sim": self.sim.to_dict(),
            "genome_dim": self.genome_dim,
            "episode_steps": self.controller.T,
            "closing_steps": self.controller.C,
            "control_dt": self.sim.time_step * self.robot.sim_steps_per_control,
            "pybullet_api_version": pb.getAPIVersion(),
            "assets_digest": self.assets_digest(),
            **({"mujoco": _mujoco_settings()} if self.backend == "mujoco" else {}),
        }

    def assets_digest(self) -> str:
        """Hash of every model file this task's world loads (robot and object models and their
        meshes, by content): runs whose digests differ simulate different geometry."""
        from e2r.assets.packs import assets_digest

        return assets_digest([self.robot, self.object])

    def close(self) -> None:
        if self._world is not None:
            self._world.close()
            self._world = None

    def __getstate__(self) -> dict:  # never pickle a physics client
        return {"robot": self.robot, "object": self.object, "sim": self.sim, "backend": self.backend}

    def __setstate__(self, state: dict) -> None:
        self.robot, self.object, self.sim = state["robot"], state["object"], state["sim"]
        self.backend = state.get("backend", DEFAULT_BACKEND)
        self.__post_init__()


def make_task(
    robot: str | RobotSpec = "kuka_claw",
    object: str | ObjectSpec = "pb_mug",
    assets: str | os.PathLike | list | None = None,
    sim: SimConfig | str | None = None,
    backend: str | None = None,
) -> GraspTask:
    """The task for ``robot`` grasping ``object`` (names from ``e2r robots`` / ``e2r objects``, or specs).

    ``assets`` is an asset folder, or several searched in order (a list, or a string separated by
    ``os.pathsep``; default: ``$E2R_ASSETS``): they hold the model files of the
    built-in robots and objects that are not in ``pybullet_data`` (``baxter_2f``, ``kuka_allegro``,
    the YCB objects) and any user packs (``DIR/robots/<name>/robot.toml``,
    ``DIR/objects/<name>/object.toml``), found by name. The robot is set up for the object (its
    ``per_object`` entry, e.g. Baxter's finger slot) and every model path is checked here, so a
    missing file is reported before any simulation. ``sim``: physics settings (a SimConfig), or
    a backend name (``"pybullet"``, the default, or ``"mujoco"``); ``backend`` names the backend
    when ``sim`` is a SimConfig. Raises UnknownNameError, AssetError or E2RError.
    """
    if isinstance(sim, str):
        if backend is not None and backend != sim:
            raise E2RError(f"make_task: sim={sim!r} and backend={backend!r} disagree; give one of them")
        backend, sim = sim, None
    backend = check_backend(backend or DEFAULT_BACKEND)
    if backend == "mujoco":
        import importlib.util

        if importlib.util.find_spec("mujoco") is None:
            raise E2RError("the MuJoCo backend needs the mujoco package: pip install 'e2r[mujoco]' (mujoco==4.0.1)")
    folders = asset_folders(assets)
    r = robot if isinstance(robot, RobotSpec) else get_robot(robot, folders)
    o = object if isinstance(object, ObjectSpec) else get_object(object, folders)
    r = bind_assets(r.for_object(o.name), folders)
    o = bind_assets(o, folders)
    for spec in (r, o):
        resolve_model(spec.root, spec.model)  # AssetError naming the missing file
    return GraspTask(r, o, sim or SimConfig(), backend)


def physics_revision(backend: str) -> int:
    """e2r's revision of the simulated system of ``backend`` (see :data:`e2r.physics.PHYSICS_REVISION`)."""
    from e2r.physics import PHYSICS_REVISION

    return PHYSICS_REVISION[backend]


def backend_version(backend: str) -> str:
    """``"<backend> <version>"`` of the installed simulator, without building a world."""
    from importlib import metadata

    try:
        return f"{backend} {metadata.version(backend)}"
    except metadata.PackageNotFoundError:
        return f"{backend} (not installed)"


def _mujoco_settings() -> dict:
    from e2r.physics.mujoco import SETTINGS

    return SETTINGS.to_dict()
