"""A scene populated by actors, with no Qt: the model of the application and of ``paak populate``.

A session holds one scene and a list of actors. An actor is one clip in the scene: its keyframe method and
lambdas, the weights it uses (the method's, or the user's edits), the candidates its last placement found
and the one chosen, their metrics, a name, a colour, the scene frame its clip starts at, and whether it is
locked (kept where it is when the others are placed again). Placed actors are moving obstacles for the
actors placed after them (``paak.placement.obstacles``).

The project file (``*.paak.json``, version 2) stores all of it but the heavy data (grids, posed bodies),
which is recomputed from the files on opening; version-1 projects (one clip) open as one actor.
"""

from __future__ import annotations

import colorsys
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from paak.errors import InputError
from paak.io.atomic import write_json
from paak.io.json_file import read_json
from paak.io.labels import override_rules
from paak.io.orientation import UP_AXES
from paak.keyframes.geometric import LAMBDA_M, LAMBDA_S
from paak.keyframes.weights import DEFAULT_METHOD, METHODS, KeyframeWeights
from paak.metrics import FIGURES, Metrics
from paak.pipeline import PlacementOutcome, PreparedClip, run_placement, touch_up_placement, weigh
from paak.posture import POSTURE_INDEX
from paak.scene import Scene
from paak.touchup import TOUCH_UP_DEFAULT, TouchUpReport
from paak.transforms import transform_points

# paak.placement's search is imported by the functions that place, so that the application can import this module
# and draw a room before anything needs it.
if TYPE_CHECKING:
    from paak.placement import Candidate, Obstacle, Progress, SearchSettings

FORMAT = "paak-studio-project"
VERSION = 2
SUFFIX = ".paak.json"


@dataclass(frozen=True)
class Config:
    """What the user sets for an actor's run: the keyframe method, K_g's lambdas and the search's size."""

    method: str = DEFAULT_METHOD
    lambda_s: float = LAMBDA_S
    lambda_m: float = LAMBDA_M
    grid_step: float = 0.2  # metres
    seeds: int = 10
    iterations: int = 60
    seed: int = 0  # the search's random seed: the same seed, the same placement

    def search_settings(self) -> SearchSettings:
        """The placement search settings."""
        from paak.placement import SearchSettings

        return SearchSettings(grid_step=self.grid_step, seeds=self.seeds, iterations=self.iterations,
                              seed=self.seed)


@dataclass(frozen=True, eq=False)
class TouchedUp:
    """An actor's touch-up for one placement (``paak.touchup``): the fitted clip (the placed one when the stage left
    it as placed) and the report, with what it was fitted from, to tell whether it is still the actor's."""

    source: PreparedClip  # the clip as placed
    transform: np.ndarray  # [4, 4] the placement it was fitted to
    prepared: PreparedClip  # the touched-up clip and body
    report: TouchUpReport

    def fits(self, prepared: PreparedClip | None, transform: np.ndarray) -> bool:
        """Whether this is the touch-up of that clip at that placement."""
        return prepared is self.source and np.array_equal(transform, self.transform)


def touch_up_actor(scene: Scene, actor: Actor, body_model: str | Path | None = None) -> TouchedUp:
    """An actor's placed clip touched up to the scene (its chosen placement; its metrics spare measuring it again)."""
    fitted, report = touch_up_placement(scene, actor.ready, actor.transform, actor.metrics, body_model)
    return TouchedUp(actor.ready, actor.transform.copy(), fitted, report)


def actor_colour(index: int) -> tuple[float, float, float]:
    """A distinct RGB colour in [0, 1] per actor (golden-ratio hues, warm first: the first is the body's tan)."""
    return colorsys.hsv_to_rgb((0.08 + index * 0.618034) % 1.0, 0.45, 0.93)


@dataclass(eq=False)  # an entity: equal to itself only, so ``in`` and ``index`` on actor lists find that actor
class Actor:
    """One clip in the scene and its placement (mutable: the session edits it in place)."""

    name: str
    clip_path: str
    config: Config = field(default_factory=Config)
    prepared: PreparedClip | None = None  # posed body and interactions (recomputed from the file, not saved)
    weights: KeyframeWeights | None = None  # the method's weights (recomputed, not saved)
    used: np.ndarray | None = None  # [T] the weights in use when edited; None: the method's
    candidates: list[Candidate] = field(default_factory=list)
    chosen: int = -1
    metrics: Metrics | None = None
    colour: tuple[float, float, float] = (0.93, 0.72, 0.52)
    start_frame: int = 0  # the scene frame its clip's first frame plays at
    locked: bool = False
    placed_with: tuple[Config, np.ndarray] | None = None  # the settings and weights its placement was searched with
    # Shown, exported and an obstacle touched up (``paak.touchup``); saved in the project (a project without it, from
    # before the touch-up, opens without it).
    touch_up: bool = False
    touched: TouchedUp | None = None  # its last touch-up (recomputed, not saved: the stage is deterministic)

    @property
    def placement_stale(self) -> bool:
        """Whether its settings or weights changed since its placement was searched (Run again to update it)."""
        if not self.placed or self.placed_with is None:
            return False
        config, used = self.placed_with
        current = self.weights_in_use()
        return config != self.config or current is None or not np.array_equal(current, used)

    @property
    def placed(self) -> bool:
        """Whether it has a chosen placement."""
        return 0 <= self.chosen < len(self.candidates)

    @property
    def transform(self) -> np.ndarray:
        """[4, 4] clip -> world of the chosen placement (identity when not placed)."""
        return self.candidates[self.chosen].transform if self.placed else np.eye(4)

    @property
    def frames(self) -> int:
        """Number of frames of its clip (0 before it is prepared)."""
        return 0 if self.prepared is None else self.prepared.body.num_frames

    @property
    def ready(self) -> PreparedClip:
        """Its prepared clip (``ValueError`` before it is prepared)."""
        if self.prepared is None:
            raise ValueError(f"actor {self.name!r}: its clip is not prepared yet")
        return self.prepared

    @property
    def fit(self) -> TouchedUp | None:
        """Its touch-up of the chosen placement, when it is asked for and computed (else None)."""
        touched = self.touched
        if not self.touch_up or touched is None or not self.placed or not touched.fits(self.prepared, self.transform):
            return None
        return touched

    @property
    def touch_up_due(self) -> bool:
        """Whether a touch-up is asked for and not computed for the chosen placement yet."""
        return self.touch_up and self.placed and self.prepared is not None and self.fit is None

    @property
    def shown(self) -> PreparedClip:
        """Its clip as shown, exported and met by the others: touched up when asked for and computed, else as
        placed (``ValueError`` before it is prepared)."""
        fit = self.fit
        return self.ready if fit is None else fit.prepared

    def weights_in_use(self) -> np.ndarray | None:
        """[T] the edited weights, else the method's, else None (not weighed yet)."""
        if self.used is not None:
            return self.used
        return None if self.weights is None else self.weights.used

    def clip_frame(self, scene_frame: int) -> int:
        """Its clip's frame shown at a scene frame: clamped, as a player holds the first and last pose."""
        return int(np.clip(scene_frame - self.start_frame, 0, max(self.frames - 1, 0)))

    def as_obstacle(self) -> Obstacle:
        """The placed actor as a moving obstacle for others."""
        if not self.placed:
            raise ValueError(f"actor {self.name!r} is not placed")
        from paak.placement import obstacle

        return obstacle(self.shown.body, self.transform, self.start_frame)

    def clear_placement(self) -> None:
        """Forget its candidates, metrics and touch-up."""
        self.candidates, self.chosen, self.metrics, self.touched = [], -1, None, None


@dataclass
class Session:
    """A scene and its actors (mutable); ``paak.session.read_project`` and ``write_project`` save it."""

    scene_path: str | None = None
    scene: Scene | None = None
    actors: list[Actor] = field(default_factory=list)
    frame: int = 0  # the scene frame shown
    # (x_min, y_min, x_max, y_max) metres: areas no actor's body may enter (a walkway kept clear, a piece of
    # furniture left alone): ``SearchSettings.exclude`` of every actor's search
    exclude: list[tuple[float, float, float, float]] = field(default_factory=list)
    # object name pattern -> class name: the designer's corrections of the classes read from the scene (issue 25),
    # the labels argument of its loading, written to the labels sidecar on request
    labels: dict[str, str] = field(default_factory=dict)
    up: str | None = None  # the scene file's up axis (None: as read: detected for OBJ and PLY)

    # --- actors ----------------------------------------------------------------------------------

    def unique_name(self, wanted: str, ignore: Actor | None = None) -> str:
        """``wanted``, or ``wanted 2``, ``wanted 3``... if another actor has the name."""
        taken = {a.name for a in self.actors if a is not ignore}
        name, count = wanted, 2
        while name in taken:
            name, count = f"{wanted} {count}", count + 1
        return name

    def add_actor(self, clip_path: str | Path, prepared: PreparedClip | None = None, name: str | None = None,
                  config: Config | None = None) -> Actor:
        """A new actor for a clip, named after the file unless named, in the next colour."""
        actor = Actor(name=self.unique_name(name or Path(clip_path).stem), clip_path=str(clip_path),
                      config=config or Config(), prepared=prepared, colour=actor_colour(len(self.actors)),
                      touch_up=TOUCH_UP_DEFAULT)
        self.actors.append(actor)
        return actor

    def duplicate(self, actor: Actor) -> Actor:
        """A copy of an actor (same clip, settings and weights, not placed), in the next colour."""
        copy = replace(actor, name=self.unique_name(actor.name), candidates=[], chosen=-1, metrics=None,
                       colour=actor_colour(len(self.actors)), locked=False, touched=None,
                       used=None if actor.used is None else actor.used.copy())
        self.actors.append(copy)
        return copy

    def remove(self, actor: Actor) -> int:
        """Remove an actor; its former index."""
        index = self.actors.index(actor)
        del self.actors[index]
        return index

    def rename(self, actor: Actor, name: str) -> str:
        """Give an actor a name no other actor has; the name given."""
        name = name.strip()
        if not name:
            raise InputError(None, "an actor needs a name")
        actor.name = self.unique_name(name, ignore=actor)
        return actor.name

    def obstacles_for(self, actor: Actor) -> list[Obstacle]:
        """The other placed actors, as moving obstacles."""
        return [other.as_obstacle() for other in self.actors
                if other is not actor and other.placed and other.prepared is not None]

    def shown_transform(self, actor: Actor) -> np.ndarray:
        """[4, 4] where an actor is shown and exported: its chosen placement, or before it has one, standing on
        the scene's floor nearest the room's middle (not at the scene's origin, often outside the room)."""
        if actor.placed or self.scene is None or actor.prepared is None:
            return actor.transform
        return floor_preview(self.scene, actor.prepared)

    @property
    def timeline_frames(self) -> int:
        """Frames of the scene's timeline: until the last actor's clip ends."""
        return max((a.start_frame + a.frames for a in self.actors), default=0)

    # --- placement -------------------------------------------------------------------------------

    def place(self, actor: Actor, progress: Callable[[Progress], None] | None = None,
              cancel: Callable[[], bool] | None = None) -> PlacementOutcome:
        """Place one actor against the other placed actors and keep the result on it (chosen: the best)."""
        if self.scene is None or actor.prepared is None:
            raise InputError(None, "open a scene and prepare the actor's clip first")
        if actor.weights is None:
            actor.weights = weigh(actor.prepared, actor.config.method, lambda_s=actor.config.lambda_s,
                                  lambda_m=actor.config.lambda_m)
        weights = actor.weights if actor.used is None else replace(actor.weights, used=actor.used)
        outcome = run_placement(self.scene, actor.prepared, weights, self.search_settings(actor), progress,
                                cancel, self.obstacles_for(actor), actor.start_frame)
        self.install(actor, outcome)
        return outcome

    def search_settings(self, actor: Actor) -> SearchSettings:
        """The search settings of an actor's placement: its own, clear of the session's excluded areas."""
        return replace(actor.config.search_settings(), exclude=tuple(self.exclude))

    @staticmethod
    def install(actor: Actor, outcome: PlacementOutcome) -> None:
        """Keep a placement's candidates and metrics on the actor, the best chosen."""
        actor.candidates, actor.chosen, actor.metrics = list(outcome.result.candidates), 0, outcome.metrics
        actor.placed_with = (actor.config, np.array(outcome.weights.used))  # the weights the search had

    def placement_order(self, actors: list[Actor] | None = None) -> list[Actor]:
        """The unlocked actors (or those given) most constrained first: lying, then sitting, then reaching,
        then the rest (walks), each group in the session's order."""
        chosen = [a for a in self.actors if not a.locked] if actors is None else actors
        return sorted(chosen, key=_constraint_rank)

    def place_all(self, progress: Callable[[int, Actor, Progress], None] | None = None,
                  cancel: Callable[[], bool] | None = None) -> list[Actor]:
        """Place every unlocked actor in turn, most constrained first, each against those placed before it
        and the locked ones; the actors in the order they were placed."""
        order = self.placement_order()
        for actor in order:
            actor.clear_placement()
        for index, actor in enumerate(order):
            report = None if progress is None else _reporting(progress, index, actor)
            self.place(actor, report, cancel)
        return order

    def inter_actor(self) -> dict[str, float]:
        """``closest_m``, ``penetration_m`` and ``touching_frames`` between the placed actors over the timeline
        (``paak.placement.obstacles.inter_actor_metrics``)."""
        from paak.placement.obstacles import body_spheres, inter_actor_metrics

        placed = [a for a in self.actors if a.placed and a.prepared is not None]
        spheres = []
        for actor in placed:
            own = body_spheres(actor.shown.body)
            spheres.append(replace(own, centres=transform_points(own.centres, actor.transform),
                                   pelvis=transform_points(own.pelvis, actor.transform)))
        return inter_actor_metrics(spheres, [a.start_frame for a in placed])


def floor_preview(scene: Scene, prepared: PreparedClip) -> np.ndarray:
    """[4, 4] clip -> world putting the clip's mean pelvis over the floor cell nearest the middle of the scene's
    floor and its own floor on that floor, unturned: a place to show a clip before it is placed."""
    floor = np.isfinite(scene.floor_height)
    if not floor.any():
        return np.eye(4)
    cells = np.argwhere(floor)
    middle = cells.mean(axis=0)
    ix, iy = cells[np.argmin(((cells - middle) ** 2).sum(axis=1))]
    target = scene.origin[:2] + scene.cell * np.array([ix, iy])
    pelvis = prepared.body.joints[:, 0, :2].mean(axis=0)
    transform = np.eye(4)
    transform[:2, 3] = target - pelvis
    transform[2, 3] = scene.floor_height[ix, iy] - prepared.interactions.floor_height
    return transform


def _reporting(progress: Callable[[int, Actor, Progress], None], index: int,
               actor: Actor) -> Callable[[Progress], None]:
    """A placement's progress callback that says which actor of ``place_all`` it is."""
    return lambda event: progress(index, actor, event)


def _constraint_rank(actor: Actor) -> int:
    """0 for a clip that lies, 1 sits, 2 reaches, 3 otherwise (by its frames' postures)."""
    if actor.prepared is None:
        return 3
    posture = actor.prepared.interactions.posture
    for rank, name in enumerate(("lying", "sitting", "reaching")):
        if (posture == POSTURE_INDEX[name]).any():
            return rank
    return 3


# --- the project file --------------------------------------------------------------------------------


def write_project(path: str | Path, session: Session) -> None:
    """Write the session as a version-2 project, atomically, paths absolute."""
    write_json(path, {
        "format": FORMAT, "version": VERSION,
        "scene": None if session.scene_path is None else str(Path(session.scene_path).resolve()),
        "frame": session.frame,
        "exclude": [list(box) for box in session.exclude],
        "labels": dict(session.labels),
        "up": session.up,
        "actors": [_actor_record(actor) for actor in session.actors],
    })


def _actor_record(actor: Actor) -> dict:
    return {
        "name": actor.name,
        "clip": str(Path(actor.clip_path).resolve()),
        "settings": asdict(actor.config),
        "weights": None if actor.used is None else [float(w) for w in actor.used],
        "colour": list(actor.colour),
        "start_frame": actor.start_frame,
        "locked": actor.locked,
        "touch_up": actor.touch_up,
        "placement": None if not actor.candidates else {
            "candidates": [{"translation": [float(v) for v in c.translation], "yaw": float(c.yaw),
                            "energy": float(c.energy)} for c in actor.candidates],
            "chosen": actor.chosen,
            "transform": actor.transform.tolist(),
            "metrics": None if actor.metrics is None else actor.metrics.as_dict(),
        },
    }


def read_project(path: str | Path) -> Session:
    """A session from a project file (version 2, or 1 as one actor), without scene or clips loaded: the
    caller prepares them (``Session.scene``, ``Actor.prepared``). Relative paths are taken from the file's
    folder. Bad files raise ``InputError`` naming the file."""
    data = read_json(path)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(path, f'not a PAAK Studio project (expected "format": "{FORMAT}")')
    version = data.get("version")
    if version not in (1, VERSION):
        raise InputError(path, f"project version {version!r} is not supported (expected 1 or {VERSION})")
    folder = Path(path).resolve().parent
    try:
        records = [_version1_actor(data)] if version == 1 else list(data["actors"])
        session = Session(scene_path=None if data.get("scene") is None else str(folder / data["scene"]),
                          frame=int(data.get("frame", 0)),
                          exclude=[_box(box) for box in data.get("exclude") or []],
                          labels={str(k): str(v) for k, v in (data.get("labels") or {}).items()},
                          up=_up(data.get("up")))
        for index, record in enumerate(records):
            session.actors.append(_actor_from(record, folder, index))
    except (AttributeError, KeyError, TypeError, ValueError) as error:
        raise InputError(path, f"malformed project ({type(error).__name__}: {error})") from None
    override_rules(Path(path), session.labels)  # an unknown class named in the project's corrections
    for actor in session.actors:
        _check_actor(path, actor)
    return session


def _up(value: object) -> str | None:
    if value is not None and value not in UP_AXES:
        raise ValueError(f"up axis {value!r} is not one of {', '.join(UP_AXES)}")
    return None if value is None else str(value)


def _box(values: list) -> tuple[float, float, float, float]:
    """An excluded area (x_min, y_min, x_max, y_max) as saved (``ValueError`` unless four finite numbers, min
    below max)."""
    x_min, y_min, x_max, y_max = (float(v) for v in values)
    if not (np.isfinite([x_min, y_min, x_max, y_max]).all() and x_min < x_max and y_min < y_max):
        raise ValueError(f"an excluded area must be [x_min, y_min, x_max, y_max], got {values}")
    return x_min, y_min, x_max, y_max


def _version1_actor(data: dict) -> dict:
    """A version-1 project's clip, settings, weights and placement as one actor record."""
    return {"name": Path(data["clip"]).stem, "clip": data["clip"], "settings": data.get("settings"),
            "weights": data.get("weights"), "placement": data.get("placement")}


def _actor_from(record: dict, folder: Path, index: int) -> Actor:
    from paak.placement import Candidate

    defaults = Config()
    names = {f.name for f in fields(Config)}
    config = Config(**{k: type(getattr(defaults, k))(v) for k, v in (record.get("settings") or {}).items()
                       if k in names})
    placement = record.get("placement") or {}
    candidates = [Candidate(np.asarray(c["translation"], float), float(c["yaw"]), float(c["energy"]))
                  for c in placement.get("candidates", [])]
    colour = record.get("colour")
    return Actor(
        name=str(record.get("name") or Path(record["clip"]).stem), clip_path=str(folder / record["clip"]),
        config=config, used=None if record.get("weights") is None else np.asarray(record["weights"], float),
        candidates=candidates, chosen=int(placement.get("chosen", -1)), metrics=_metrics(placement.get("metrics")),
        colour=actor_colour(index) if colour is None else (float(colour[0]), float(colour[1]), float(colour[2])),
        start_frame=int(record.get("start_frame", 0)), locked=bool(record.get("locked", False)),
        touch_up=bool(record.get("touch_up", False)))


def _check_actor(path: str | Path, actor: Actor) -> None:
    if actor.config.method not in METHODS:
        raise InputError(path, f"unknown method {actor.config.method!r}; expected one of {', '.join(METHODS)}")
    used = actor.used
    if used is not None and (used.ndim != 1 or not np.isfinite(used).all() or (used < 0).any()):
        raise InputError(path, '"weights" must be a list of finite, non-negative numbers')
    if actor.candidates and not actor.placed:
        raise InputError(path, f"chosen placement {actor.chosen} is not one of the {len(actor.candidates)} "
                               "candidates")
    if actor.start_frame < 0:
        raise InputError(path, f"actor {actor.name!r} starts at frame {actor.start_frame}: must be 0 or later")


def _metrics(saved: dict | None) -> Metrics | None:
    """Saved metrics, or None (measured again on opening) when absent or from a version with other metrics."""
    if not saved or set(saved) != set(FIGURES):
        return None
    return Metrics.from_dict(saved)
