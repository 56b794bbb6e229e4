"""The application's model: a thin Qt adapter over ``paak.session.Session`` and the selected actor.

The session (scene, actors, scene frame) is the one copy of the state; the model adds what a desktop editor needs
around it, one concern a floor, each built on the one below:

- ``app.tasks.TaskHost``: background tasks (one result per slot, failures to ``error``) and the placement process;
- ``app.state.ModelState``: the selected actor, the state queries and the signals for the views;
- ``app.placing.PlacingModel``: placement searches and metrics;
- ``app.project.ProjectModel``: project files, export and shutdown;
- ``StudioModel`` (here): loading a scene or clip and every edit of an actor (its weights, name, lock, start
  frame; adding and removing actors), of the classes and of the excluded areas, each an undo command
  (``app.commands``).

Results of tasks are applied in the GUI thread if they still belong to the state (``app.staleness``). The weights,
settings, candidates and metrics the panels show are the selected actor's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np

from app.commands import ActorPresence, SetActorField, SetExclusions, SetLabels, SetWeights
from app.project import ProjectModel, weights_for
from app.staleness import still_posed, weighing
from app.tasks import describe
from app.touchup import TouchUps
from app.workers import Task, TaskKind, TaskRunner
from paak.classes import CLASS_NAMES
from paak.errors import InputError
from paak.io.labels import exact_pattern, write_sidecar
from paak.io.scene_mesh import SceneMesh
from paak.keyframes.weights import KeyframeWeights
from paak.pipeline import PreparedClip, prepare_clip
from paak.scene import Scene, load_scene
from paak.session import Actor, Config

STRUCTURE = {"wall", "floor", "ceiling", "void"}  # not furniture: never picked
EXCLUDE_MARGIN = 0.1  # metres kept clear around an excluded object


def object_label(mesh: SceneMesh, index: int) -> str:
    """A scene object as menus and the view name it: "armchair (chair)"."""
    return f"{mesh.object_names[index]} ({CLASS_NAMES[mesh.object_classes[index]].replace('_', ' ')})"


class StudioModel(ProjectModel):
    """The session, the selected actor, the undo stack and the background tasks, with signals for the views; here
    the loading and the undoable edits."""

    def __init__(self, runner: TaskRunner | None = None) -> None:
        super().__init__(runner)
        self.touch_ups = TouchUps(self)  # the actors' touch-ups (app.touchup), computed when their placement changes

    # --- loading ---------------------------------------------------------------------------------

    def open_scene(self, path: str | Path, confirm: Callable[[], bool] = lambda: True, up: str | None = None
                   ) -> Task:
        """Load a scene and its grids in a worker; once loaded, and if ``confirm()`` agrees (asked only then, so a
        broken file fails without a question), it replaces the scene and clears the placements. ``up`` overrides an
        OBJ's or PLY's detected up axis."""
        path = str(path)

        def job(report, cancelled):
            return load_scene(path, progress=lambda fraction, message: report((fraction, message)), up=up)

        def loaded(scene: Scene) -> None:
            if confirm():
                self._set_scene(path, scene)
                self.session.up = up
                self.fileOpened.emit(path)

        return self._start(TaskKind.SCENE, f"Loading {Path(path).name}", job, loaded, "Cannot open scene",
                           progressed=self._progress(TaskKind.SCENE))

    def _set_scene(self, path: str, scene: Scene) -> None:
        self.cancel_placement()
        self.session.scene_path, self.session.scene = path, scene
        self.session.exclude, self.picked = [], None  # areas and objects of the old room
        self.session.labels, self.session.up = {}, None  # and its corrections
        for actor in self.session.actors:
            actor.clear_placement()
        self._send_to_placer()
        self.sceneChanged.emit()
        self.pickedChanged.emit()
        self.exclusionsChanged.emit()
        self.placementChanged.emit(None)
        self.metricsChanged.emit()
        self._inter_timer.start()
        self._set_modified(self.modified or self.project_path is not None)

    def add_clip(self, path: str | Path) -> Task:
        """Prepare a clip and its weights in a worker; on success it is a new actor (undoably), selected, with
        the current settings. The File menu, drag and drop and the command line open clips this way."""
        path, config = str(path), self.defaults

        def job(report, cancelled):
            report((0.1, "posing the body"))
            prepared = prepare_clip(path)
            report((0.8, "keyframe weights"))
            return prepared, weights_for(prepared, config)

        def add(result: tuple[PreparedClip, KeyframeWeights]) -> None:
            actor = self.session.add_actor(path, result[0], config=config)
            actor.weights = result[1]
            modified = self.modified
            self._push_presence(actor, len(self.session.actors) - 1, True, f"Add {actor.name}")
            if self.project_path is None:  # as a first clip before: a change only once there is a project file
                self._set_modified(modified)
            self.fileOpened.emit(path)

        return self._start(TaskKind.CLIP, f"Preparing {Path(path).name}", job, add, "Cannot open clip",
                           slot=object(), progressed=self._progress(TaskKind.CLIP))  # every clip added counts

    # --- actors ----------------------------------------------------------------------------------

    def duplicate_actor(self, actor: Actor | None = None) -> Actor | None:
        """A copy of an actor (default: the selected one), not placed, added undoably and selected."""
        actor = self.actor if actor is None else actor
        if actor is None:
            return None
        copy = self.session.duplicate(actor)
        self._push_presence(copy, len(self.session.actors) - 1, True, f"Duplicate {actor.name}")
        return copy

    def remove_actor(self, actor: Actor | None = None) -> bool:
        """Remove an actor (default: the selected one), undoably."""
        actor = self.actor if actor is None else actor
        if actor is None or actor not in self.session.actors:
            return False
        self._push_presence(actor, self.session.actors.index(actor), False, f"Remove {actor.name}")
        return True

    def rename_actor(self, actor: Actor, name: str) -> bool:
        """Rename an actor, undoably; a name another actor has gets a number (``Session.unique_name``)."""
        name = name.strip()
        if not name:
            self.error.emit("Cannot rename", "an actor needs a name")
            self.actorChanged.emit(actor)  # the views show the name it keeps
            return False
        name = self.session.unique_name(name, ignore=actor)
        if name == actor.name:
            return False
        self.undo_stack.push(SetActorField(self._set_field, actor, "name", actor.name, name,
                                           f"Rename {actor.name} to {name}"))
        return True

    def set_locked(self, actor: Actor, locked: bool) -> bool:
        """Lock an actor (Place all keeps it where it is) or unlock it, undoably."""
        if actor.locked == locked:
            return False
        self.undo_stack.push(SetActorField(self._set_field, actor, "locked", actor.locked, locked,
                                           f"{'Lock' if locked else 'Unlock'} {actor.name}"))
        return True

    def set_start_frame(self, actor: Actor, frame: int) -> bool:
        """Set the scene frame an actor's clip starts at (0 or later), undoably; its placement stays."""
        frame = max(0, int(frame))
        if actor.start_frame == frame:
            return False
        self.undo_stack.push(SetActorField(self._set_field, actor, "start_frame", actor.start_frame, frame,
                                           f"Start {actor.name} at frame {frame}"))
        return True

    def _push_presence(self, actor: Actor, index: int, adding: bool, text: str) -> None:
        """Add an actor to the session at ``index`` (or remove it, ``adding`` False) as one undo step."""
        self.undo_stack.push(ActorPresence(self._insert, self._take, actor, index, adding, text))

    def _insert(self, actor: Actor, index: int) -> None:
        if actor not in self.session.actors:
            self.session.actors.insert(min(index, len(self.session.actors)), actor)
        self._actors_edited()
        self.select(actor)

    def _take(self, actor: Actor) -> None:
        if actor is self.placing_actor:
            self.cancel_placement()
        if actor in self.queue:
            self.queue.remove(actor)
        index = self.session.remove(actor)
        if self.actor is actor:
            actors = self.session.actors
            self.actor = actors[min(index, len(actors) - 1)] if actors else None
            self.selectionChanged.emit()
        self._actors_edited()

    def _actors_edited(self) -> None:
        self.actorsChanged.emit()
        self.timelineChanged.emit()
        self.set_frame(self.frame)  # within the timeline
        self.placementChanged.emit(None)
        self._send_to_placer()
        self._inter_timer.start()
        self._set_modified(True)

    def _set_field(self, actor: Actor, name: str, value: object) -> None:
        setattr(actor, name, value)
        self.select(actor)
        self.actorChanged.emit(actor)
        if name == "start_frame":
            self.timelineChanged.emit()
            self.set_frame(self.frame)
            self._inter_timer.start()
        self._set_modified(True)

    # --- settings and weights --------------------------------------------------------------------

    def set_config(self, **changes: object) -> None:
        """Change the selected actor's settings (and so the defaults for new actors); a new method or lambda
        recomputes its method weights (in use, undoably)."""
        actor, old = self.actor, self.config
        config = self.defaults = dataclasses.replace(old, **changes)
        if actor is not None:
            actor.config = config
        if config == old:
            return
        self.configChanged.emit()
        if actor is not None:
            self._set_modified(True)
            self._reweigh(actor, old)

    def restore_config(self, config: Config) -> None:
        """Settings remembered from an earlier run, for the actors added from now on: not an unsaved change."""
        self.defaults = config
        if self.actor is None:
            self.configChanged.emit()

    def _reweigh(self, actor: Actor, old: Config) -> None:
        """Recompute an actor's method weights in a worker if the method or a lambda differs from ``old``'s."""
        if actor.prepared is None or weighing(actor.config) == weighing(old):
            return
        prepared, config, before = actor.prepared, actor.config, (old, actor.weights)

        def applied(weights: KeyframeWeights) -> None:
            if still_posed(self.session, actor, prepared) and weighing(actor.config) == weighing(config):
                self.undo_stack.push(SetWeights(self._apply_weights, actor, actor.weights_in_use(), weights.used,
                                                f"{config.method} weights", methods=(before, (config, weights))))

        self._start(TaskKind.WEIGH, f"Weighing frames ({config.method})",
                    lambda report, cancelled: weights_for(prepared, config), applied, "Cannot compute the weights",
                    slot=(TaskKind.WEIGH, id(actor)))

    def _apply_weights(self, actor: Actor, used: np.ndarray,
                       method: tuple[Config, KeyframeWeights] | None = None) -> None:
        """Put an actor's weights in use (and the method they came from) back: undo and redo of weight edits."""
        self.select(actor)
        if method is not None:
            config, actor.weights = method
            changed = weighing(config) != weighing(actor.config)
            actor.config = dataclasses.replace(actor.config, method=config.method, lambda_s=config.lambda_s,
                                               lambda_m=config.lambda_m)
            if changed and actor is self.actor:
                self.configChanged.emit()
        # None stands for the method's own weights, as in the project file
        actor.used = None if actor.weights is not None and np.array_equal(used, actor.weights.used) else used.copy()
        if actor is self.actor:
            self.weightsChanged.emit()
        self._set_modified(True)

    def _edit(self, after: np.ndarray, text: str, gesture: int | None = None) -> bool:
        if self.used is None:
            return False
        if after.sum() <= 0:
            self.error.emit("Cannot edit the weights", "at least one frame must keep a weight above zero")
            return False
        self.undo_stack.push(SetWeights(self._apply_weights, self.actor, self.used, after, text, gesture))
        return True

    def pin_frame(self, frame: int) -> bool:
        """Make a frame of the selected actor's clip a keyframe: its weight becomes 1 or the current maximum."""
        if self.used is None or not 0 <= frame < self.frames:
            return False
        after = self.used.copy()
        after[frame] = max(1.0, float(self.used.max()))
        return self._edit(after, f"Pin frame {frame}")

    def drag_weight(self, frame: int, value: float, gesture: int) -> bool:
        """Set one clip frame's weight (not below 0); calls with the same gesture are one undo step."""
        if self.used is None or not 0 <= frame < self.frames:
            return False
        after = self.used.copy()
        after[frame] = max(0.0, float(value))
        return self._edit(after, f"Set weight of frame {frame}", gesture)

    def zero_range(self, first: int, last: int) -> bool:
        """Set the weights of clip frames first..last (inclusive) to zero."""
        if self.used is None:
            return False
        first, last = sorted((max(first, 0), min(last, self.frames - 1)))
        after = self.used.copy()
        after[first:last + 1] = 0.0
        return self._edit(after, f"Zero frames {first}-{last}")

    def reset_weights(self) -> bool:
        """The selected actor back to its method's weights."""
        if self.weights is None or not self.edited:
            return False
        return self._edit(self.weights.used.copy(), "Reset weights")

    def pick(self, origin: np.ndarray, direction: np.ndarray, seen_through: frozenset[int] = frozenset()) -> int | None:
        """Pick the piece of furniture a ray from the view first hits (walls, floor and ceiling are never picked;
        ``seen_through``: walls the view has cut away), or none; the picked object."""
        hit = None if self.scene is None else self.scene.mesh.ray_hit(origin, direction, seen_through)
        kind = None if hit is None else CLASS_NAMES[self.scene.mesh.object_classes[hit[0]]]
        self.set_picked(None if hit is None or kind in STRUCTURE else hit[0])
        return self.picked

    def set_picked(self, index: int | None) -> None:
        """Pick a scene object (None: nothing)."""
        if index != self.picked:
            self.picked = index
            self.pickedChanged.emit()

    def picked_name(self) -> str:
        """The picked object's name and class ("sofa (sofa)"), or ""."""
        return "" if self.picked is None or self.scene is None else object_label(self.scene.mesh, self.picked)

    def place_here(self) -> Task | None:
        """Place the selected actor on the picked piece of furniture and around it."""
        if self.picked is None:
            self.error.emit("Cannot place here", "pick a piece of furniture first: click it in the view")
            return None
        return self.place_on(self.picked)

    def set_picked_class(self, cls: str) -> bool:
        """Correct the picked object's class (undoable): kept in the project, the scene read again with it."""
        if self.picked is None or self.scene is None:
            self.error.emit("Cannot set the class", "pick a piece of furniture first: click it in the view")
            return False
        name = self.scene.mesh.object_names[self.picked]
        after = {exact_pattern(name): cls, **{k: v for k, v in self.session.labels.items() if k != exact_pattern(name)}}
        self.undo_stack.push(SetLabels(self._set_labels, self.session.labels, after,
                                       f"Class of {name}: {cls.replace('_', ' ')}"))
        return True

    def _set_labels(self, labels: dict[str, str]) -> Task | None:
        """Read the scene again with these class corrections (in a worker); the placements stay."""
        self.session.labels = dict(labels)
        self._set_modified(True)
        path, up = self.session.scene_path, self.session.up
        if path is None:
            return None

        def job(report, cancelled):
            return load_scene(path, labels=labels, up=up,
                              progress=lambda fraction, message: report((fraction, message)))

        def loaded(scene: Scene) -> None:
            self.session.scene = scene
            self._send_to_placer()
            self.sceneChanged.emit()
            self.pickedChanged.emit()

        return self._start(TaskKind.SCENE, f"Reading {Path(path).name} with its classes", job, loaded,
                           "Cannot set the class", progressed=self._progress(TaskKind.SCENE))

    def write_labels_sidecar(self) -> Path | None:
        """Write the class corrections into the scene's labels sidecar (``<scene>.labels.json``), so that every
        later reading of the scene, on the command line too, has them; the path written, or None."""
        if self.session.scene_path is None or not self.session.labels:
            self.error.emit("Nothing to write", "correct the class of a piece of furniture first")
            return None
        try:
            return write_sidecar(Path(self.session.scene_path), self.session.labels)
        except (InputError, OSError) as error:
            self.error.emit("Cannot write the labels sidecar", describe(error))
            return None

    def exclude_picked(self) -> bool:
        """Keep every body out of the picked object and 10 cm around it (undoable)."""
        if self.picked is None or self.scene is None:
            self.error.emit("Cannot exclude", "pick a piece of furniture first: click it in the view")
            return False
        name = self.scene.mesh.object_names[self.picked]
        return self.exclude_area(self.scene.mesh.object_region(self.picked, EXCLUDE_MARGIN), f"Exclude {name}")

    def exclude_area(self, box: tuple[float, float, float, float], text: str = "Exclude an area") -> bool:
        """Keep every body out of a floor rectangle (x_min, y_min, x_max, y_max) from the next placement on
        (undoable); a rectangle with no area is refused."""
        x_min, y_min, x_max, y_max = box
        if not (x_min < x_max and y_min < y_max):
            return False
        box = (float(x_min), float(y_min), float(x_max), float(y_max))
        self.undo_stack.push(SetExclusions(self._set_exclusions, self.session.exclude, [*self.session.exclude, box],
                                           text))
        return True

    def clear_exclusions(self) -> None:
        """Allow every area again (undoable)."""
        if self.session.exclude:
            self.undo_stack.push(SetExclusions(self._set_exclusions, self.session.exclude, [], "Clear excluded areas"))

    def _set_exclusions(self, boxes: list[tuple[float, float, float, float]]) -> None:
        self.session.exclude = list(boxes)
        self._set_modified(True)
        self.exclusionsChanged.emit()

