"""User-facing errors.

Every error a user can cause (bad name, bad genome, bad file) is an :class:`E2RError`. The CLI
prints its message on one line, without a traceback, and exits with status 2.
"""

from __future__ import annotations


class E2RError(Exception):
    """An error caused by the user's input; its message names the problem and the fix."""


class UnknownNameError(E2RError, KeyError):
    """An unknown robot or object name."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class AssetError(E2RError):
    """A missing or malformed model file, or an object that does not come to rest."""


class GenomeError(E2RError, ValueError):
    """A genome batch of the wrong shape or with non-finite values."""


class MetricsError(E2RError, ValueError):
    """Bad metric input (box, cell size, shapes, counts) or a mesh that cannot be read."""
