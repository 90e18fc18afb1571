"""Judging repertoires: campaign reports and their statistics, figures, robustness scores.

* :mod:`e2r.analysis.report`: ``e2r compare --report-only`` / ``e2r plot``: tables, tests, figures;
* :mod:`e2r.analysis.viz`: matplotlib figures of a run or a campaign;
* :mod:`e2r.analysis.robustness`: ``e2r robustness`` and ``e2r select``: grasps re-run under
  perturbations;
* :mod:`e2r.analysis.audit`: ``e2r audit``: is each success a grasp (what carries it, penetration,
  spin, a frozen hold, a wrist shake, the gripper opened, the other backend).

The metrics themselves (AC, GC, statistics) are pure numpy in :mod:`e2r.metrics`.
"""
