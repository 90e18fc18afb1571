"""Pure-numpy core of the algorithms (no simulator import): novelty, selection, operators, archives.

The novelty function is ``e2r.core.novelty.novelty`` (not re-exported here, so that the name
``e2r.core.novelty`` keeps meaning the module).
"""

from e2r.core.archive import ArrayStore, SuccessArchive
from e2r.core.novelty import KDTREE_MAX_DIM, eligible_rows, multi_novelty
from e2r.core.operators import explore_refine_sigmas, gaussian_mutation, uniform_genomes
from e2r.core.selection import most_novel, multi_bc_select, refill, sample_indices

__all__ = [
    "KDTREE_MAX_DIM",
    "ArrayStore",
    "SuccessArchive",
    "eligible_rows",
    "explore_refine_sigmas",
    "gaussian_mutation",
    "most_novel",
    "multi_bc_select",
    "multi_novelty",
    "refill",
    "sample_indices",
    "uniform_genomes",
]
