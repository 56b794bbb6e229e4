"""Scene label rules: object names -> mpcat40 classes (labels argument, then sidecar, then keyword table)."""

from __future__ import annotations

import fnmatch
import glob
import json
import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from paak.classes import CLASS_INDEX, CLASS_NAMES
from paak.errors import InputError
from paak.io.atomic import write_json
from paak.io.json_file import read_json
from paak.resources import resource

LABELS_PATH = resource("labels.json")

Rules = tuple[tuple[str, int], ...]  # (lower-case glob or keyword, class index), in priority order


@dataclass(frozen=True)
class LabelRules:
    """Name -> class rules: override globs (checked first, in order) then the keyword table."""

    overrides: Rules
    keywords: Rules
    given: int = 0  # how many of the overrides came from the labels argument (the rest: the sidecar)

    def classify(self, names: list[str]) -> int | None:
        """Class of the first name (node name first, then mesh name) that a rule matches, or None."""
        found = self.match(names)
        return None if found is None else found[0]

    def match(self, names: list[str]) -> tuple[int, str] | None:
        """(class, where the rule came from: 'labels', 'sidecar' or 'name') of the first matching rule, or None."""
        names = [n for n in names if n]
        for index, (pattern, cls) in enumerate(self.overrides):
            if any(fnmatch.fnmatchcase(n.lower(), pattern) for n in names):
                return cls, "labels" if index < self.given else "sidecar"
        for name in names:
            found = _keyword_class(name, self.keywords)
            if found is not None:
                return found, "name"
        return None


def tokens(name: str) -> list[str]:
    """Lower-case words of a name: 'cabinetBed_2' -> ['cabinet', 'bed', '2']."""
    return [t.lower() for t in re.findall(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+", name)]


def _keyword_class(name: str, keywords: Rules) -> int | None:
    """First keyword rule equal to a token of the name, else the longest keyword inside the name."""
    words = set(tokens(name))
    words |= {t[:-1] for t in words if t.endswith("s")} | {t[:-2] for t in words if t.endswith("es")}
    for keyword, cls in keywords:
        if keyword in words:
            return cls
    lowered = name.lower()
    found = [(len(k), -i, cls) for i, (k, cls) in enumerate(keywords) if len(k) >= 3 and k in lowered]
    return max(found)[2] if found else None


@cache
def keyword_table() -> Rules:
    """The keyword rules of paak/resources/labels.json, in priority order."""
    return tuple((keyword.lower(), CLASS_INDEX[name]) for keyword, name in read_json(LABELS_PATH)["rules"])


def override_rules(source: Path | None, mapping: Any) -> Rules:
    """Validate a {glob: class name} mapping (from a sidecar, or the labels argument when source is None)."""
    if not isinstance(mapping, dict):
        raise InputError(source, "labels must be a JSON object mapping name patterns to class names")
    rules = []
    for pattern, name in mapping.items():
        if not isinstance(name, str) or name not in CLASS_INDEX:
            raise InputError(source, f"unknown class {name!r} for pattern {pattern!r}; "
                                     f"known classes: {', '.join(CLASS_NAMES)}")
        rules.append((str(pattern).lower(), CLASS_INDEX[name]))
    return tuple(rules)


def sidecar_path(scene: Path) -> Path:
    """The labels sidecar of a scene file: '<scene>.labels.json' next to it."""
    return scene.with_name(scene.stem + ".labels.json")


def _read_sidecar(scene: Path) -> tuple[Any, bytes]:
    """The sidecar's parsed JSON and raw bytes ({} and b'' when there is none)."""
    side = sidecar_path(scene)
    if not side.is_file():
        return {}, b""
    raw = side.read_bytes()  # the bytes, not only the JSON: they go into the scene digest
    try:
        return json.loads(raw), raw
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(side, f"labels sidecar is not valid JSON ({error})") from None


def label_rules(scene: Path, labels: dict[str, str] | None) -> tuple[LabelRules, bytes]:
    """Rules for a scene (labels argument, then sidecar, then keyword table) and the sidecar's bytes."""
    sidecar, raw = _read_sidecar(scene)
    given = override_rules(None, labels or {})
    return LabelRules(given + override_rules(sidecar_path(scene), sidecar), keyword_table(), len(given)), raw


def exact_pattern(name: str) -> str:
    """The override pattern that matches one object name and no other (its glob characters escaped)."""
    return glob.escape(name).lower()


def write_sidecar(scene: Path, corrections: dict[str, str]) -> Path:
    """Write corrections into the scene's labels sidecar, atomically: they come first (the first matching pattern
    wins), the sidecar's other patterns after them; returns the sidecar's path."""
    side = sidecar_path(Path(scene))
    existing, _ = _read_sidecar(Path(scene))
    override_rules(side, existing)
    override_rules(None, corrections)
    merged = {**corrections, **{k: v for k, v in existing.items() if k not in corrections}}
    write_json(side, merged)
    return side
