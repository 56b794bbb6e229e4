"""Entry point of the bundled ``paak-studio`` executable (PyInstaller): ``app.main:main``.

Where there is no display (no $DISPLAY / $WAYLAND_DISPLAY) it sets EGL_PLATFORM=surfaceless (Open3D's offscreen
renderer through Mesa) and QT_QPA_PLATFORM=offscreen before Open3D or Qt is imported; values already set win.
"""

import multiprocessing
import os
import sys


def headless_environment() -> None:
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


if __name__ == "__main__":
    multiprocessing.freeze_support()  # the render process is started from this executable
    headless_environment()
    from app.main import main

    sys.exit(main())
