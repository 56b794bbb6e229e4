"""The environment make setup builds is the one requirements-lock.txt records (issue 24)."""

from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

LOCK = Path(__file__).resolve().parents[1] / "requirements-lock.txt"


def _normal(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_every_installed_package_is_pinned_in_the_lock_file() -> None:
    pins = dict(line.split("==") for line in LOCK.read_text().splitlines() if line and not line.startswith("#"))
    pins = {_normal(name): version for name, version in pins.items()}
    installed = {_normal(d.metadata["Name"]): d.version.split("+")[0] for d in metadata.distributions()}
    installed.pop("paak-studio", None)
    unpinned = sorted(name for name in installed if name not in pins)
    moved = sorted(f"{name} {installed[name]} (lock: {pins[name]})" for name in installed
                   if name in pins and pins[name] != installed[name])
    assert not unpinned and not moved, f"not in requirements-lock.txt: {unpinned}; other versions: {moved}"
