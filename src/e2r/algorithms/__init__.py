"""Ask/tell algorithms (pure numpy): Random, NS, NSMBS and E2R. See :mod:`e2r.algorithms.base`."""

from e2r.algorithms.base import OPERATORS, Algorithm, NoveltyAlgorithm
from e2r.algorithms.e2r import E2R
from e2r.algorithms.ns import NS
from e2r.algorithms.nsmbs import NSMBS
from e2r.algorithms.random_search import RandomSearch

ALGORITHMS: dict[str, type[Algorithm]] = {cls.name: cls for cls in (RandomSearch, NS, NSMBS, E2R)}
"""Algorithm name ("random", "ns", "nsmbs", "e2r") -> class."""

__all__ = ["ALGORITHMS", "E2R", "NS", "NSMBS", "OPERATORS", "Algorithm", "NoveltyAlgorithm", "RandomSearch"]
