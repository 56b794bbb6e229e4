"""How long work reports how far it is: the callables the scene's loading and grid building call.

Below the scene (``paak.scene``) and the grid builder (``paak.grids``), which both take one.
"""

from __future__ import annotations

from collections.abc import Callable

ReportLoading = Callable[[float, str], None]  # (fraction done, what is being done) while grids are built
