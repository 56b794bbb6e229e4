"""The data PAAK ships: demo room and clips, validation rooms and clips, label table, trained models.

Found through ``importlib.resources``, so they are where the installed package is, whether installed
from a wheel, in editable mode or frozen by PyInstaller.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def resource(*parts: str) -> Path:
    """The path of a shipped file or folder, e.g. ``resource("demo", "living_room.glb")``."""
    return Path(str(files(__name__).joinpath(*parts)))
