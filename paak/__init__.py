"""PAAK Studio core library: place human animations into 3D scenes with active keyframes."""

import os
import sys

# numpy asks the kernel for transparent huge pages for arrays of 4 MB or more. On virtual machines whose memory
# the host hands out lazily, the first write to such pages is 25 times slower than to ordinary ones (this
# project's 2-core VM: 0.86 s against 0.03 s for a 77 MB grid; a room's grids lost 0.5 s to it). The variable
# reaches numpy in this process if it is not imported yet, and in every child process.
os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
if "numpy" in sys.modules and os.environ["NUMPY_MADVISE_HUGEPAGE"] == "0":
    from numpy._core import multiarray as _multiarray

    _multiarray._set_madvise_hugepage(False)  # type: ignore[attr-defined]  # what the variable sets at import

__version__ = "0.1.0"
