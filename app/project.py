"""The project file: scene and clip paths, settings, edited weights and the chosen placement, as JSON."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from paak.errors import InputError
from paak.io.atomic import write_json
from paak.io.json_file import read_json
from paak.keyframes.geometric import LAMBDA_M, LAMBDA_S
from paak.keyframes.weights import DEFAULT_METHOD, METHODS
from paak.metrics import Metrics
from paak.placement import Candidate, SearchSettings

FORMAT = "paak-studio-project"
VERSION = 1
SUFFIX = ".paak.json"


@dataclass(frozen=True)
class Config:
    """What the user sets before a run: the keyframe method, K_g's lambdas and the search's size."""

    method: str = DEFAULT_METHOD
    lambda_s: float = LAMBDA_S
    lambda_m: float = LAMBDA_M
    grid_step: float = 0.2
    seeds: int = 10
    iterations: int = 60

    def search_settings(self) -> SearchSettings:
        """The placement search settings."""
        return SearchSettings(grid_step=self.grid_step, seeds=self.seeds, iterations=self.iterations)


@dataclass(frozen=True)
class Project:
    """A saved session."""

    scene: str
    clip: str
    config: Config
    used: np.ndarray | None  # the weights in use, None for the method's own
    candidates: tuple[Candidate, ...] = ()
    chosen: int = -1
    metrics: Metrics | None = None
    frame: int = 0


def write_project(path: str | Path, project: Project) -> None:
    """Write the project atomically, paths absolute."""
    write_json(path, {
        "format": FORMAT, "version": VERSION,
        "scene": str(Path(project.scene).resolve()), "clip": str(Path(project.clip).resolve()),
        "settings": asdict(project.config),
        "weights": None if project.used is None else [float(w) for w in project.used],
        "placement": None if not project.candidates else {
            "candidates": [{"translation": [float(v) for v in c.translation], "yaw": float(c.yaw),
                            "energy": float(c.energy)} for c in project.candidates],
            "chosen": project.chosen,
            "transform": project.candidates[project.chosen].transform,
            "metrics": None if project.metrics is None else project.metrics.as_dict(),
        },
        "frame": project.frame,
    })


def read_project(path: str | Path) -> Project:
    """Read a project file; relative paths are taken from the file's folder. Raises InputError."""
    data = read_json(path)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(path, f'not a PAAK Studio project (expected "format": "{FORMAT}")')
    if data.get("version") != VERSION:
        raise InputError(path, f"project version {data.get('version')!r} is not supported (expected {VERSION})")
    try:
        folder = Path(path).resolve().parent
        defaults = Config()
        config = Config(**{k: type(getattr(defaults, k))(v) for k, v in (data.get("settings") or {}).items()
                           if k in {f.name for f in fields(Config)}})
        used = None if data.get("weights") is None else np.asarray(data["weights"], float)
        placement = data.get("placement") or {}
        candidates = tuple(Candidate(np.asarray(c["translation"], float), float(c["yaw"]), float(c["energy"]))
                           for c in placement.get("candidates", []))
        metrics = _metrics(placement.get("metrics"))
        project = Project(scene=str(folder / data["scene"]), clip=str(folder / data["clip"]), config=config,
                          used=used, candidates=candidates, chosen=int(placement.get("chosen", -1)),
                          metrics=metrics, frame=int(data.get("frame", 0)))
    except (AttributeError, KeyError, TypeError, ValueError) as error:
        raise InputError(path, f"malformed project ({type(error).__name__}: {error})") from None
    if config.method not in METHODS:
        raise InputError(path, f"unknown method {config.method!r}; expected one of {', '.join(METHODS)}")
    if used is not None and (used.ndim != 1 or not np.isfinite(used).all() or (used < 0).any()):
        raise InputError(path, '"weights" must be a list of finite, non-negative numbers')
    if candidates and not 0 <= project.chosen < len(candidates):
        raise InputError(path, f"chosen placement {project.chosen} is not one of the {len(candidates)} candidates")
    return project


def _metrics(saved: dict | None) -> Metrics | None:
    """Saved metrics, or None (measured again on opening) when absent or from a version with other metrics."""
    names = {f.name for f in fields(Metrics)}
    if not saved or set(saved) != names:
        return None
    return Metrics(**{name: float(saved[name]) for name in names})
