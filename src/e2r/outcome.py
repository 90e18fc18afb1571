"""Outcome of a batch of rollouts, as numpy arrays. Pure numpy (no simulator import).

Descriptors (world frame, metres; quaternions (x, y, z, w) with the sign fixed by
:func:`canonical_quaternion`):

==== ======================================= ======  ==================  ====================
name content                                 shape   eligible when:      ``"morel"`` (option)
                                                     ``"qd_grasp"``
                                                     (default)
==== ======================================= ======  ==================  ====================
b1   object position (centre of mass) at T   (n, 3)  every valid rollout every valid rollout
b2   end-effector position at t_touch        (n, 3)  touched             success
b3   end-effector orientation at t_touch     (n, 4)  success             success
b4   end-effector position at T/2            (n, 3)  every valid rollout touched
b5   end-effector orientation at T/2         (n, 4)  touched             touched
==== ======================================= ======  ==================  ====================

"Touched" and "success" imply "valid"; an invalid rollout has no eligible descriptor.

Sources of the two conventions (:data:`ELIGIBILITY_CONVENTIONS`):

* ``"qd_grasp"`` (default), the authors' qd_grasp code (their later framework: NS, NSMBS,
  evaluation and robustness; it holds no E2R code, the paper is E2R's specification):
  Johann-Huber/qd_grasp, ``algorithms/evaluate.py``, ``evaluate_grasp_ind`` and
  ``build_behavior_vector`` with ``bd_flg='all_bd'``: the end-effector position at mid-episode is kept on every valid rollout, the
  position at first touch whenever the object was touched, the orientation at first touch only for
  successes (it is reset to None otherwise), and the mid-episode orientation only when the object
  was touched. Its ``'nsmbs'`` descriptor set is the same without b4 (our NSMBS uses b1, b2, b3, b5).
* ``"morel"``: Morel et al.'s original NSMBS code (grab-babling, ``applynoveltygrasping.py``,
  ``pos_div_pos_grip``): the end-effector position and orientation at first touch only for
  successes, the mid-episode orientation when touched. That code has no b4; this convention gives
  it b5's condition. Kept for ablations; it was the package's only convention before issue 10.

Rollouts store the default (``"qd_grasp"``) convention: ineligible rows are NaN (see
:func:`apply_eligibility`). Every other convention is a subset of it, so an algorithm built with
``eligibility="morel"`` masks the stored descriptors further (:func:`eligibility`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

DESCRIPTORS: dict[str, int] = {"b1": 3, "b2": 3, "b3": 4, "b4": 3, "b5": 4}
"""Descriptor name -> dimension."""

ELIGIBILITY_CONVENTIONS: dict[str, dict[str, str]] = {
    # the authors' qd_grasp code (Johann-Huber/qd_grasp, algorithms/evaluate.py, bd_flg='all_bd'; no E2R there)
    "qd_grasp": {"b1": "valid", "b2": "touched", "b3": "success", "b4": "valid", "b5": "touched"},
    # Morel et al.'s NSMBS code (grab-babling, applynoveltygrasping.py)
    "morel": {"b1": "valid", "b2": "success", "b3": "success", "b4": "touched", "b5": "touched"},
}
"""Convention name -> (descriptor name -> the outcome flag that makes it defined)."""

DEFAULT_ELIGIBILITY = "qd_grasp"
"""The convention rollouts are stored with, and the algorithms' default."""

ELIGIBILITY: dict[str, str] = ELIGIBILITY_CONVENTIONS[DEFAULT_ELIGIBILITY]
"""Descriptor name -> the outcome flag that makes it defined (the default convention)."""

_IMPLIED = {"valid": {"valid", "touched", "success"}, "touched": {"touched", "success"}, "success": {"success"}}
for _name, _table in ELIGIBILITY_CONVENTIONS.items():  # stored rows must hold every convention's values
    assert all(_table[b] in _IMPLIED[ELIGIBILITY[b]] for b in DESCRIPTORS), f"{_name} is not a subset of the default"


def check_eligibility(convention: str) -> str:
    """``convention`` if it names one of :data:`ELIGIBILITY_CONVENTIONS`, else ValueError."""
    if convention not in ELIGIBILITY_CONVENTIONS:
        raise ValueError(f"unknown eligibility convention {convention!r}; choose one of "
                         f"{', '.join(repr(c) for c in ELIGIBILITY_CONVENTIONS)}")
    return convention


def canonical_quaternion(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) in (x, y, z, w) with w >= 0 (and, if w == 0, the first non-zero of
    x, y, z positive), so that q and -q map to one value."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    # order of precedence for the sign: w, then x, y, z
    keys = q[..., [3, 0, 1, 2]]
    first = np.argmax(keys != 0.0, axis=-1)
    lead = np.take_along_axis(keys, first[..., None], axis=-1)
    return np.where(lead < 0.0, -q, q)


def quat_matrix(q) -> np.ndarray:
    """The rotation matrix (3, 3) of a unit quaternion (x, y, z, w), the order every quaternion of
    e2r uses (PyBullet's; MuJoCo's (w, x, y, z) is converted where it is read)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass
class Outcomes:
    """Outcome of ``n`` rollouts. Arrays are indexed by rollout; see the module docstring.

    ``t_touch`` and ``t_close`` are control steps (-1 when the object was never touched);
    ``contact_point`` (n, 3) is the first gripper-object contact point in the object's frame (m);
    ``ee_path`` (n, T, 3) float32 holds the end-effector position at every control step up to and
    including t_touch (the whole episode when never touched), NaN afterwards;
    ``lift`` (n,) is the object's height above its resting height at T (m).
    """

    valid: np.ndarray
    success: np.ndarray
    touched: np.ndarray
    t_touch: np.ndarray
    t_close: np.ndarray
    b1: np.ndarray
    b2: np.ndarray
    b3: np.ndarray
    b4: np.ndarray
    b5: np.ndarray
    contact_point: np.ndarray
    ee_path: np.ndarray
    table_contact: np.ndarray
    self_collision: np.ndarray
    lift: np.ndarray

    def __len__(self) -> int:
        return int(self.valid.shape[0])

    @property
    def eligible(self) -> dict[str, np.ndarray]:
        """Descriptor name -> (n,) bool mask of the rollouts where it is defined (default convention)."""
        return eligibility(self.valid, self.touched, self.success)

    def eligible_under(self, convention: str = DEFAULT_ELIGIBILITY) -> dict[str, np.ndarray]:
        """Descriptor name -> (n,) bool mask under ``convention`` (a key of :data:`ELIGIBILITY_CONVENTIONS`)."""
        return eligibility(self.valid, self.touched, self.success, convention)

    def descriptors(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in DESCRIPTORS}

    def __getitem__(self, idx) -> "Outcomes":
        """Rows ``idx`` (an int, slice, index array or mask) as a new Outcomes."""
        if isinstance(idx, (int, np.integer)):
            idx = [int(idx)]
        return type(self)(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    @staticmethod
    def concatenate(parts: list["Outcomes"]) -> "Outcomes":
        cls = type(parts[0]) if parts else Outcomes  # a subclass (e.g. PerturbedOutcomes) keeps its fields
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)})

    def row(self, i: int) -> dict:
        """JSON-ready summary of rollout ``i`` (what ``e2r rollout`` prints)."""
        out: dict = {
            "valid": bool(self.valid[i]),
            "success": bool(self.success[i]),
            "touched": bool(self.touched[i]),
            "t_touch": int(self.t_touch[i]) if self.t_touch[i] >= 0 else None,
        }
        for name in DESCRIPTORS:
            v = getattr(self, name)[i]
            out[name] = None if np.isnan(v).any() else [float(x) for x in v]
        return out


def eligibility(valid: np.ndarray, touched: np.ndarray, success: np.ndarray,
                convention: str = DEFAULT_ELIGIBILITY) -> dict[str, np.ndarray]:
    """Per-descriptor (n,) eligibility masks from the (n,) outcome flags, following
    ``ELIGIBILITY_CONVENTIONS[convention]`` (default :data:`ELIGIBILITY`)."""
    table = ELIGIBILITY_CONVENTIONS[check_eligibility(convention)]
    valid = np.asarray(valid, dtype=bool)
    flags = {
        "valid": valid,
        "touched": valid & np.asarray(touched, dtype=bool),
        "success": valid & np.asarray(success, dtype=bool),
    }
    return {name: flags[flag] for name, flag in table.items()}


def empty_outcomes(n: int, episode_steps: int) -> Outcomes:
    """Outcomes of ``n`` rollouts, all invalid and NaN, to be filled in."""
    nan3 = np.full((n, 3), np.nan)
    nan4 = np.full((n, 4), np.nan)
    return Outcomes(
        valid=np.zeros(n, bool),
        success=np.zeros(n, bool),
        touched=np.zeros(n, bool),
        t_touch=np.full(n, -1, np.int64),
        t_close=np.full(n, -1, np.int64),
        b1=nan3.copy(),
        b2=nan3.copy(),
        b3=nan4.copy(),
        b4=nan3.copy(),
        b5=nan4.copy(),
        contact_point=nan3.copy(),
        ee_path=np.full((n, episode_steps, 3), np.nan, np.float32),
        table_contact=np.zeros(n, bool),
        self_collision=np.zeros(n, bool),
        lift=np.full(n, np.nan),
    )


def apply_eligibility(out: Outcomes) -> Outcomes:
    """Set every descriptor row ineligible under the default convention to NaN (in place) and
    return ``out`` (rollouts are stored this way; see the module docstring)."""
    for name, mask in out.eligible.items():
        getattr(out, name)[~mask] = np.nan
    return out
