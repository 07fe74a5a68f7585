"""Opening what the user names on the command line, every problem as a clear exit."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from campaign.errors import InvalidInput

if TYPE_CHECKING:
    from campaign.planning import Inputs
    from cts_core.rig import Rig


def open_rig(name_or_path: str) -> Rig:
    """A built-in rig or a rig file; exit 2 naming every problem.

    Through the cache of validated rigs (schemas.rig_cache): the commands that open a
    rig alone are the small ones a person types most.
    """
    from schemas.problems import SourceError
    from schemas.rig_cache import load_rig_cached

    try:
        return load_rig_cached(name_or_path)
    except SourceError as exc:
        raise InvalidInput(str(exc)) from None


def open_matrix(matrix: Path, rig: str | None) -> Inputs:
    """A run matrix with its rig; exit 2 with every problem as FILE:LINE:COLUMN."""
    from campaign.planning import open_inputs_or_exit

    return open_inputs_or_exit(matrix, rig)
