"""Repertoire metrics of the paper's "Metrics" section, as pure numpy functions (no simulator import).

* **Success rate** (:func:`run_success`, :func:`wilson_interval`) and **repertoire size**
  (:func:`repertoire_size`, :func:`mean_ci`).
* **Approach coverage (AC)** (:func:`approach_coverage`, :func:`visited_cells`): the operational-space
  box is cut into cubic cells; AC is the fraction of cells visited by the end-effector at least once
  along the successful paths (world frame, metres).
* **Grasp coverage (GC)** (:func:`grasp_coverage`, :func:`contact_voxels`): number of 1 cm voxels of
  the object frame holding at least one first gripper-object contact point; optionally as a fraction
  of the voxels crossed by the object's surface (:func:`surface_voxels`, :func:`e2r.assets.meshes.sample_mesh_surface`,
  :func:`e2r.assets.meshes.read_obj`, :func:`mesh_surface_voxels`).
* **Curves against rollouts** (:func:`coverage_curves`, :func:`repertoire_curves`): successes, AC and
  GC after the first ``c`` rollouts of a run, for many checkpoints ``c`` at once, in O(n log n).
* **Campaign statistics**: :func:`wilson_interval`, :func:`mean_ci` (Student t),
  :func:`mann_whitney` (two-sided Mann-Whitney U), :func:`holm` (Holm-Bonferroni adjusted p-values).

Paths can be given as a list of ``(len_i, 3)`` arrays, as a flat ``(m, 3)`` array plus ``offsets``
``(n + 1,)`` (path ``i`` is ``flat[offsets[i]:offsets[i + 1]]``, the layout of ``repertoire.npz``),
or as a :class:`e2r.runs.repertoire.Repertoire` / mapping holding ``ee_path`` and ``ee_path_offsets``.
Non-finite points (NaN padding) are ignored everywhere.

Modules: :mod:`e2r.metrics.coverage` (AC, GC, curves, tracker), :mod:`e2r.metrics.stats` (success,
size, statistics), :mod:`e2r.metrics.records` (a run's ``metrics.jsonl``). Every public name is
importable from ``e2r.metrics``.
"""

from e2r.assets.meshes import read_obj, sample_mesh_surface, triangle_areas
from e2r.errors import MetricsError
from e2r.metrics.coverage import (AC_CELL, AC_CELL_4CM3, GC_VOXEL, CoverageTracker, approach_coverage, as_flat_paths, cell_centers,
                                  cell_ids, contact_voxels, coverage_curves, grasp_coverage, grid_shape,
                                  mesh_surface_voxels, n_cells, repertoire_curves, snap_to_surface, split_paths,
                                  surface_voxels, visited_cells, with_extra_points)
from e2r.metrics.records import flatten_record, load_metrics, read_metrics_jsonl
from e2r.metrics.stats import (MANN_WHITNEY_EXACT_MAX, holm, mann_whitney, mean_ci, repertoire_size,
                               rollouts_to_first_success, run_success, wilson_interval)

__all__ = [
    "AC_CELL", "AC_CELL_4CM3", "GC_VOXEL", "MANN_WHITNEY_EXACT_MAX", "CoverageTracker", "MetricsError", "approach_coverage",
    "as_flat_paths", "cell_centers", "cell_ids", "contact_voxels", "coverage_curves", "flatten_record",
    "grasp_coverage", "grid_shape", "holm", "load_metrics", "mann_whitney", "mean_ci", "mesh_surface_voxels", "n_cells",
    "read_metrics_jsonl", "read_obj", "repertoire_curves", "repertoire_size", "rollouts_to_first_success",
    "run_success", "sample_mesh_surface", "snap_to_surface", "split_paths", "surface_voxels", "triangle_areas",
    "visited_cells", "wilson_interval", "with_extra_points",
]
