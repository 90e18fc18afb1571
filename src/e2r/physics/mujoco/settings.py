"""MuJoCo's solver and contact settings (:class:`MuJoCoSettings`, chosen by measurement:
docs/mujoco.md) and the self-collision pairs' margin and gap."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

try:
    import mujoco
except ImportError:  # pragma: no cover - mujoco is the optional extra e2r[mujoco]
    mujoco = None

PAIR_MARGIN = -1.0
"""m: margin of the self-collision pairs: MuJoCo makes a contact active when it is deeper than its
margin, so no robot-robot contact ever pushes."""
PAIR_GAP = 1.01
"""m: gap of the self-collision pairs: contacts closer than margin + gap (1 cm, as up to revision 2)
are detected, and reported as inactive."""
MESH_SUFFIXES = (".stl", ".obj")
"""Mesh files MuJoCo reads here (PyBullet's cylinders and boxes need no file)."""


@dataclass(frozen=True)
class MuJoCoSettings:
    """MuJoCo's solver and contact settings (chosen by measurement, docs/mujoco.md)."""

    substeps: int = 1
    """MuJoCo steps per physics step of ``SimConfig.time_step`` (MuJoCo's timestep is their ratio)."""
    stride: int = 1
    """Physics steps of ``SimConfig.time_step`` per MuJoCo step (MuJoCo's timestep is ``stride x
    time_step / substeps``); it must divide the robot's ``sim_steps_per_control``. The rollout still
    counts physics steps of ``time_step``: MuJoCo steps at the end of every ``stride`` of them, and
    the state seen in between is the last MuJoCo step's."""
    refsafe: bool = True
    """MuJoCo's refsafe: a solref time constant acts as at least 2 timesteps (off: as given)."""
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    impratio: float = 1.0
    iterations: int = 50
    ls_iterations: int = 20
    noslip_iterations: int = 10
    """Iterations of MuJoCo's no-slip post-processing of friction forces (0: off). Without it a small
    object resting on or squeezed by a few contact points with torsional friction gets spurious spin
    kicks (an apple at rest on the table: 5 rad/s out of nothing with a torsional coefficient of
    0.03 m), which is how the claw lost its grasps in revision 1 (docs/mujoco.md)."""
    tolerance: float = 1e-8
    sleep: bool = True
    """MuJoCo's sleeping (``mjENBL_SLEEP``): a resting object falls asleep and its table contacts are
    not computed until something awake touches it; the robot (actuated) never sleeps. The settle runs
    without it (the same settled state), every restore wakes everything. Physics revision 4 (off:
    revision 3's outcomes)."""
    sleep_tolerance: float = 1e-3
    """MuJoCo's ``sleep_tolerance``: the velocity below which a tree may fall asleep."""
    condim: int = 4
    """Of the object's contacts (with the robot, the table, the floor): 3: sliding friction only;
    4: plus torsional friction (a single contact point then resists spinning, as a PyBullet contact
    patch of several points does); 6: plus rolling friction."""
    spin_rolling: str = "pack"
    """Torsional and rolling coefficients of the object's contacts: "fixed": ``torsional_friction``
    and ``rolling_friction`` on every contact of the object; "pack": PyBullet's combined
    coefficients, the object's ``spinning_friction`` / ``rolling_friction`` times the other body's
    lateral friction (Bullet's ``calculateCombinedSpinningFriction``; the robot's and the table's own
    spinning and rolling friction are 0), times ``spin_rolling_scale``."""
    torsional_friction: float = 0.03
    """m: torsional friction coefficient of robot-object contacts (MuJoCo's unit: torque / normal force)."""
    rolling_friction: float = 0.0
    """m: rolling friction coefficient of robot-object contacts ("fixed", condim 6)."""
    spin_rolling_scale: float = 1.0
    contact_margin: float = 0.0
    """m: MuJoCo margin of robot and object geoms (contacts act from this distance: an inflated hull)."""
    solref: tuple[float, float] = (0.0085, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    """Contacts with the robot: time constant just above MuJoCo's floor of 2 timesteps (softer, the
    default 0.02 s, lets the Allegro palm sink into a pushed mug and shoot it away); MuJoCo's default solimp."""
    support_solref: tuple[float, float] = (0.01, 1.0)
    support_solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    """Contacts of the table and the floor: stiffer, so that the 0.9 kg drill stands as in PyBullet."""
    servo_tau_steps: float = 10.0
    """PyBullet's position gain 0.1: the velocity target is (q* - q) / (this x dt)."""
    held_max_velocity: float = 10.0
    """rad/s: velocity cap of held joints (PyBullet's held joints have none; they start on target)."""
    link_damping: float = 0.04
    """1/s: PyBullet's default linear and angular damping of a body, on the object's free joint."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


SETTINGS = MuJoCoSettings()


def mujoco_version() -> str:
    return mujoco.__version__ if mujoco is not None else "not installed"


