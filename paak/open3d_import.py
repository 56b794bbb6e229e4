"""Open3D imported without what its ``__init__`` imports eagerly and PAAK never uses.

Its machine-learning package (scikit-learn, SciPy's statistics, pandas: 1.5-2 s) and its Plotly viewer (Dash and
Plotly: 0.4 s) are most of a 3 s import. Placeholders stand in while Open3D is imported and are removed
afterwards, so that a later import of one of them imports the real one.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType

# The modules left out, with the names Open3D imports from them.
UNUSED_OPEN3D = {"open3d.ml": (), "open3d.visualization.draw_plotly": ("draw_plotly", "draw_plotly_server")}


def import_open3d() -> None:
    """Import Open3D (its renderer included) without ``UNUSED_OPEN3D``, unless it is imported already."""
    if "open3d" in sys.modules:
        return
    for name, functions in UNUSED_OPEN3D.items():
        sys.modules[name] = placeholder = ModuleType(name)
        for function in functions:
            setattr(placeholder, function, _not_imported)
    try:
        importlib.import_module("open3d")
    finally:
        for name in UNUSED_OPEN3D:
            del sys.modules[name]


def _not_imported(*args: object, **kwargs: object) -> None:
    raise RuntimeError("Open3D's Plotly viewer was not imported (paak.open3d_import)")
