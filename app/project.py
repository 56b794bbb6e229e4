"""Project files and export on the application's state: a session replaced by an opened project, the project
saved, and the scene with its actors written as GLB, USDZ or a video, each in a worker; and the model's shutdown.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from pathlib import Path

from app import video
from app.geometry import BodyArrays, Frame, SceneArrays
from app.placing import PlacingModel
from app.staleness import weighing
from app.tasks import describe
from app.workers import Task, TaskKind, TaskRunner
from paak.body import BodySequence
from paak.errors import InputError
from paak.interaction import Interactions
from paak.io.scene_mesh import SceneMesh
from paak.keyframes.weights import KeyframeWeights
from paak.pipeline import PreparedClip, prepare_clip, weigh
from paak.scene import Scene, load_scene
from paak.session import Config, Session, read_project, write_project


def weights_for(prepared: PreparedClip, config: Config) -> KeyframeWeights:
    """The configured method's weights with the configured lambdas (in a worker)."""
    return weigh(prepared, config.method, lambda_s=config.lambda_s, lambda_m=config.lambda_m)


class ProjectModel(PlacingModel):
    """Opening and saving projects, export, and stopping the background work."""

    def __init__(self, runner: TaskRunner | None = None) -> None:
        super().__init__(runner)
        self._video: Task | None = None  # the last video export

    def set_session(self, session: Session, project_path: str | None = None) -> None:
        """Replace the session with one whose scene and actors' clips and weights are loaded (an opened project,
        or a new one): the first actor selected, the undo history and unsaved changes cleared."""
        self.cancel_placement()
        self.session, self.project_path = session, project_path
        self.actor = session.actors[0] if session.actors else None
        self.live, self.inter_actor, self.picked = None, None, None
        self.undo_stack.clear()
        self.sceneChanged.emit()
        self.pickedChanged.emit()
        self.exclusionsChanged.emit()
        self.actorsChanged.emit()
        self.selectionChanged.emit()
        self.timelineChanged.emit()
        self.placementChanged.emit(None)
        session.frame = int(min(max(session.frame, 0), max(self.timeline_frames - 1, 0)))
        self.frameChanged.emit(session.frame)
        self._send_to_placer()
        self._measured = {}
        # Placements that come with the session were searched with its excluded areas, as far as anyone knows.
        self._clear_of = {actor: tuple(session.exclude) for actor in session.actors if actor.placed}
        for actor in session.actors:
            if actor.placed and actor.metrics is None:  # saved while they were being measured
                self._measure(actor)
            elif actor.placed:
                self._keep_metrics(actor, actor.candidates[actor.chosen], actor.metrics)
        self._measure_candidates()
        self._measure_inter_actor()
        self._set_modified(False)

    def save_project(self, path: str | Path) -> bool:
        """Write the session as a project file atomically (small: done in the GUI thread)."""
        if self.session.scene_path is None:
            self.error.emit("Cannot save the project", "open a scene first")
            return False
        try:
            write_project(path, self.session)
        except OSError as error:
            self.error.emit("Cannot save the project", f"{path}: {error.strerror or error}")
            return False
        self.project_path = str(path)
        self._set_modified(False)
        self.projectSaved.emit(str(path))
        return True

    def open_project(self, path: str | Path, confirm: Callable[[], bool] = lambda: True) -> Task | None:
        """Read a project (version 2, or 1 as one actor) and load its scene and clips in a worker; the current
        session stays until that succeeds and ``confirm()`` (asked only then) agrees."""
        path = str(path)
        try:
            session = read_project(path)
        except InputError as error:
            self.error.emit("Cannot open project", describe(error))
            return None

        def job(report, cancelled):
            if session.scene_path is None:
                raise InputError(path, "the project names no scene")
            scene = load_scene(session.scene_path, labels=session.labels, up=session.up,
                               progress=lambda fraction, message: report((0.7 * fraction, message)))
            prepared: dict[str, PreparedClip] = {}
            weighed: dict[tuple, KeyframeWeights] = {}
            inputs = []
            for index, actor in enumerate(session.actors):  # actors of one clip share its posed body
                report((0.7 + 0.3 * index / len(session.actors), f"preparing {actor.name}"))
                if actor.clip_path not in prepared:
                    prepared[actor.clip_path] = prepare_clip(actor.clip_path)
                clip, key = prepared[actor.clip_path], (actor.clip_path, *weighing(actor.config))
                if key not in weighed:
                    weighed[key] = weights_for(clip, actor.config)
                weights = weighed[key]
                if actor.used is not None and len(actor.used) != len(weights.used):
                    raise InputError(path, f"actor {actor.name!r} has {len(actor.used)} weights but its clip "
                                           f"{actor.clip_path} has {len(weights.used)} frames")
                inputs.append((clip, weights))
            return scene, inputs

        def loaded(result: tuple[Scene, list[tuple[PreparedClip, KeyframeWeights]]]) -> None:
            if not confirm():
                return
            session.scene = result[0]
            for actor, (prepared, weights) in zip(session.actors, result[1], strict=True):
                actor.prepared, actor.weights = prepared, weights
            self.set_session(session, path)
            self.fileOpened.emit(path)

        return self._start(TaskKind.PROJECT, f"Opening {Path(path).name}", job, loaded, "Cannot open project",
                           progressed=self._progress(TaskKind.PROJECT))

    def export_glb(self, path: str | Path) -> Task | None:
        """Write the scene with every actor at its chosen placement (or the clip frame) as GLB, in a worker: one
        animation, "populated", each actor in its colour from its start frame."""

        def write(meshes: list, bodies: list) -> None:
            from paak.io.gltf_export import export_glb  # SciPy, pygltflib

            export_glb(path, meshes, bodies, one_animation="populated")

        return self._export_scene(path, write, TaskKind.EXPORT)

    def export_usdz(self, path: str | Path) -> Task | None:
        """The same as ``export_glb`` as USDZ (or USDA, by the suffix), in a worker; its own slot, so a GLB and a
        USDZ export can run at once. Without usd-core the error dialog says how to install it."""

        def write(meshes: list, bodies: list) -> None:
            from paak.io.usd_export import export_usd  # pxr (usd-core, an optional extra): imported in the worker

            export_usd(path, meshes, bodies)

        return self._export_scene(path, write, "usd")

    def _export_scene(self, path: str | Path, write: Callable[[list, list], None], slot: Hashable) -> Task | None:
        """Run ``write(meshes, bodies)`` in a worker on the scene and every actor (chosen placement or clip frame, its
        colour, its start frame); ``exported`` gets the path."""
        actors = [a for a in self.session.actors if a.prepared is not None]
        if self.scene is None or not actors:
            self.error.emit("Cannot export", "open a scene and a clip first")
            return None
        path, scene = str(path), self.scene
        # Each actor as shown: touched up where asked for (app.touchup); a touch-up not computed yet is computed here.
        placed = [(a.name, self.display_clip(a).body, self.session.shown_transform(a), (*a.colour, 1.0), a.start_frame,
                   (a.ready, a.transform.copy(), a.metrics) if a.touch_up_due else None) for a in actors]

        def job(report, cancelled):
            from paak.io.gltf_export import PlacedBody, scene_export_meshes

            write(scene_export_meshes(scene.mesh), [
                PlacedBody(name, body if due is None else self.placer.touch_up(scene, *due)[0].body, *rest)
                for name, body, *rest, due in placed])
            return path

        return self._start(TaskKind.EXPORT, f"Exporting {Path(path).name}", job, self.exported.emit, "Cannot export",
                           slot=slot)

    def export_video(self, path: str | Path, requests: list[Frame], scene: SceneMesh | None,
                     bodies: dict[int, tuple[BodySequence, Interactions]], fps: float) -> Task | None:
        """Draw the view's requests (a turntable, the timeline played) in a worker and write them as an animated
        GIF or PNG (``app.video``), atomically; cancel with ``cancel_export``."""
        if scene is None or not requests:
            self.error.emit("Cannot export a video", "open a scene first")
            return None
        path = str(path)

        def job(report, cancelled):
            images = video.render(requests, SceneArrays.of(scene),
                                  {key: BodyArrays.of(*body) for key, body in bodies.items()},
                                  lambda payload: report((0.95 * payload[0], payload[1])), cancelled)
            if images is None:
                return None
            report((0.95, f"writing {Path(path).name}"))
            video.write_animation(path, images, fps)
            return path

        self._video = self._start(TaskKind.EXPORT, f"Exporting {Path(path).name}", job, self.exported.emit,
                                  "Cannot export a video", progressed=self._progress(TaskKind.EXPORT))
        return self._video

    def cancel_export(self) -> None:
        """Stop a video export at its next frame (nothing is written)."""
        if self._video is not None:
            self._video.cancel()

    def shutdown(self) -> bool:
        """Stop the timers, the background work and the placement process (before the application quits); False
        when a task did not finish within 30 s."""
        self._inter_timer.stop()
        self._drag_measure.stop()  # it would start a measurement after the placement process has gone
        self.cancel_placement()
        self.cancel_export()
        finished = self.runner.wait(30_000)
        self.placer.stop()
        return finished
