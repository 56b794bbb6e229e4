"""Every dialog the application shows goes through these functions, so tests can replace them."""

from __future__ import annotations

import sys

from PySide6.QtWidgets import QFileDialog, QMessageBox, QWidget

from paak.io.formats import file_filter

SCENE_FILTER = file_filter("scene")
CLIP_FILTER = file_filter("clip")
PROJECT_FILTER = "PAAK Studio projects (*.paak.json *.json);;All files (*)"
GLB_FILTER = "glTF binary (*.glb)"
USD_FILTER = "USDZ for AR Quick Look (*.usdz);;USD text (*.usda)"
VIDEO_FILTER = "Animated GIF (*.gif);;Animated PNG (*.png)"


def show_error(parent: QWidget | None, title: str, message: str) -> None:
    """Tell the user what went wrong (file and problem)."""
    if _batch:
        print(f"{title}: {message}", file=sys.stderr)
    else:
        QMessageBox.critical(parent, title, message)


def show_help(parent: QWidget | None, title: str, html: str) -> None:
    """A page of help (rich text) the user reads and closes."""
    if not _batch:
        QMessageBox.information(parent, title, html)


def ask_save_changes(parent: QWidget | None, action: str) -> str:
    """Ask what to do with unsaved changes before ``action``: "save", "discard" or "cancel"."""
    if _batch:
        return "discard"
    buttons = QMessageBox.StandardButton
    answer = QMessageBox.question(parent, "Unsaved changes",
                                  f"The project has unsaved changes. Save them before {action}?",
                                  buttons.Save | buttons.Discard | buttons.Cancel, buttons.Save)
    return {buttons.Save: "save", buttons.Discard: "discard"}.get(answer, "cancel")


def open_path(parent: QWidget | None, title: str, folder: str, file_filter: str) -> str:
    """A file to open, or "" if the user cancelled."""
    return QFileDialog.getOpenFileName(parent, title, folder, file_filter)[0]


def save_path(parent: QWidget | None, title: str, folder: str, file_filter: str) -> str:
    """A file to write, or "" if the user cancelled."""
    return QFileDialog.getSaveFileName(parent, title, folder, file_filter)[0]


def set_batch(batch: bool) -> None:
    """In batch mode (``--screenshot``) errors go to stderr and unsaved changes are discarded without asking."""
    global _batch
    _batch = batch


_batch = False
