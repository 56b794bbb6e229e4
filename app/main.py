"""``paak-studio [SCENE] [CLIP] [--screenshot OUT.png [--place] [--frame N] [--size WxH]]``, or a project
(``paak-studio PROJECT.paak.json``) in place of SCENE and CLIP."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line."""
    from paak import __version__
    from paak.io.formats import suffix_list
    from paak.io.orientation import UP_AXES
    from paak.pipeline import DEMO_CLIP, DEMO_SCENE  # here: a light module for the render process to re-import

    parser = argparse.ArgumentParser(prog="paak-studio", description="PAAK Studio: place animations in 3D scenes.")
    parser.add_argument("--version", action="version", version=f"paak-studio {__version__}")
    parser.add_argument("scene", nargs="?", default=str(DEMO_SCENE),
                        help=f"scene file ({suffix_list('scene')}) or a project (.json); default: the demo room")
    parser.add_argument("clip", nargs="?", default=str(DEMO_CLIP),
                        help=f"clip file ({suffix_list('clip')}); default: the demo clip")
    parser.add_argument("--up", choices=UP_AXES, help="the scene file's up axis (default: detected for OBJ and PLY)")
    parser.add_argument("--screenshot", metavar="OUT.png", help="save a picture of the window and exit")
    parser.add_argument("--place", action="store_true", help="with --screenshot: place every unlocked actor first")
    parser.add_argument("--frame", type=int,
                        help="with --screenshot: the scene frame to show (default: the selected actor's top keyframe)")
    parser.add_argument("--size", default="1400x900", help="with --screenshot: window size WxH (default 1400x900)")
    parser.add_argument("--by-class", action="store_true", help="colour the scene by class (View menu)")
    parser.add_argument("--verbose", action="store_true",
                        help="show Qt's and the renderer's messages on the terminal (quiet unless something is wrong)")
    args = parser.parse_args(argv)
    try:
        args.width, args.height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        parser.error(f"--size must look like 1400x900, got {args.size!r}")
    return args


def configure_environment(offscreen: bool, verbose: bool = False) -> None:
    """Headless Open3D and Qt where there is no display, a private runtime folder for Qt where the session
    has none, and quiet child processes unless ``verbose`` (before Open3D or Qt is imported)."""
    from app.pipes import VERBOSE_ENV

    if verbose:
        os.environ[VERBOSE_ENV] = "1"
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if sys.platform.startswith("linux") and not (runtime and os.path.isdir(runtime) and os.access(runtime, os.W_OK)):
        os.environ["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="paak-studio-runtime-")  # mode 0700, as Qt wants
    headless = sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if headless:
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")
        if not offscreen and "QT_QPA_PLATFORM" not in os.environ:
            print("paak-studio: no display ($DISPLAY and $WAYLAND_DISPLAY are unset): the window runs offscreen and "
                  "is not visible; Ctrl+C stops it. --screenshot OUT.png saves a picture of it instead.",
                  file=sys.stderr)
    if headless or offscreen:
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


def wait_until(condition: Callable[[], bool], timeout_s: float) -> bool:
    """Turn the event loop until ``condition()`` holds or the time is up."""
    from PySide6.QtCore import QCoreApplication, QEventLoop

    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        QCoreApplication.processEvents(QEventLoop.ProcessEventsFlag.AllEvents, 50)
        time.sleep(0.005)
    return True


def screenshot(window, out: str, place: bool, frame: int | None, timeout_s: float = 600) -> int:
    """Wait for the inputs, optionally place every actor, draw the frame and save the whole window; the exit
    status."""
    from app.workers import LOADING, TaskKind

    model, errors = window.model, []
    model.error.connect(lambda title, message: errors.append(message))
    if not wait_until(lambda: errors or (model.scene and model.prepared and not any(map(model.busy, LOADING))),
                      timeout_s) or errors:
        return 2
    if place:
        model.place_all()
        if not wait_until(lambda: not model.placing, timeout_s) or not model.candidates:
            return 2
    wait_until(lambda: not model.busy(TaskKind.METRICS), timeout_s)
    top = (model.used >= 0.9 * model.used.max()).nonzero()[0]
    # default: the end of the selected actor's top keyframes
    model.set_frame(model.actor.start_frame + int(top[-1]) if frame is None else frame)
    serial = window.view.request()
    wait_until(lambda: window.view.shown_serial >= serial, timeout_s)
    wait_until(lambda: False, 0.2)  # let the widgets paint
    if not window.grab().save(out):
        print(f"{out}: cannot write the screenshot", file=sys.stderr)
        return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    """Open the main window on the scene and clip, one actor (the demo by default), or on a project."""
    args = parse_args(argv)
    configure_environment(offscreen=args.screenshot is not None, verbose=args.verbose)
    from app.render_process import start_early

    start_early()  # its start overlaps the imports below
    from PySide6.QtCore import QSettings, QtMsgType, qInstallMessageHandler
    from PySide6.QtWidgets import QApplication

    if not args.verbose:  # Qt's warnings are for developers ("propagateSizeHints"): only its errors reach users
        def errors_only(kind: QtMsgType, context: object, message: str) -> None:
            if kind in (QtMsgType.QtCriticalMsg, QtMsgType.QtFatalMsg):
                print(f"paak-studio: {message}", file=sys.stderr)

        qInstallMessageHandler(errors_only)

    from app import dialogs
    from app.window import MainWindow

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setOrganizationName("PAAK")
    app.setApplicationName("PAAK Studio")
    settings = None
    if args.screenshot:
        dialogs.set_batch(True)
        settings = QSettings(str(Path(tempfile.mkdtemp(prefix="paak-studio-")) / "settings.ini"),
                             QSettings.Format.IniFormat)  # the defaults, not the user's choices
    window = MainWindow(settings=settings)
    window.resize(args.width, args.height)
    window.show()
    if args.by_class:
        window.option_actions["colour_by_class"].setChecked(True)
    if args.scene.lower().endswith(".json"):
        window.model.open_project(args.scene)
    else:
        window.model.open_scene(args.scene, up=args.up)
        window.model.add_clip(args.clip)
    if args.screenshot:
        status = screenshot(window, args.screenshot, args.place, args.frame)
        window.shutdown()
        return status
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # Ctrl+C in the terminal quits, as for any command
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())
