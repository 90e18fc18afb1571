"""e2r: diverse open-loop grasping repertoires in PyBullet or MuJoCo with E2R and its baselines.

Importing ``e2r`` imports neither simulator; a task's backend is loaded when it is first evaluated.
"""

from __future__ import annotations

from e2r.errors import E2RError
from e2r.outcome import DESCRIPTORS, ELIGIBILITY, Outcomes
from e2r.physics.perturb import Perturbation, PerturbedOutcomes
from e2r.assets.registry import OBJECTS, ROBOTS, get_object, get_robot
from e2r.runs.repertoire import Repertoire, load_repertoire
from e2r.assets.specs import ObjectSpec, RobotSpec, SceneSpec, SimConfig, SuccessCriteria
from e2r.physics.task import GraspTask, make_task

__version__ = "0.1.0"

__all__ = [
    "DESCRIPTORS",
    "ELIGIBILITY",
    "E2RError",
    "GraspTask",
    "OBJECTS",
    "ObjectSpec",
    "Outcomes",
    "Perturbation",
    "PerturbedOutcomes",
    "ROBOTS",
    "Repertoire",
    "RobotSpec",
    "SceneSpec",
    "SimConfig",
    "SuccessCriteria",
    "get_object",
    "get_robot",
    "load_repertoire",
    "make_task",
    "__version__",
]
