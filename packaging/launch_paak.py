"""Entry point of the bundled ``paak`` executable (PyInstaller): ``paak.cli:main``.

The CLI draws nothing, but ``paak.scene`` imports Open3D, so without a display EGL_PLATFORM=surfaceless is set first.
"""

import multiprocessing
import os
import sys

if __name__ == "__main__":
    multiprocessing.freeze_support()
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    from paak.cli import main

    sys.exit(main())
