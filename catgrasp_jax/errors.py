"""The project's exception types.

Every error that bad input can cause is a :class:`CatgraspInputError`, a
subclass of :class:`ValueError`, whose message says what was wrong and what to
do about it.  The ``catgrasp`` command prints that message (no traceback) and
exits with status 2.
"""

from __future__ import annotations

__all__ = ["CatgraspError", "CatgraspInputError", "CatgraspFileNotFoundError", "CatgraspWarning"]


class CatgraspError(Exception):
    """Base class of the errors this package raises on purpose."""


class CatgraspInputError(CatgraspError, ValueError):
    """Bad input: wrong shape, non-finite values, unknown names, wrong units."""


class CatgraspFileNotFoundError(CatgraspInputError, FileNotFoundError):
    """An input file or directory that does not exist (also a ``FileNotFoundError``)."""


class CatgraspWarning(UserWarning):
    """Input that was accepted after a repair the caller should know of (e.g. dropped rows)."""
