"""The undo commands of the application's edits: each holds the state before and after and a function that puts one
of them in place (the model's, given when the edit is pushed), so that undo and redo go through the same code as the
edit itself."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtGui import QUndoCommand

from paak.keyframes.weights import KeyframeWeights
from paak.session import Actor, Config

# paak.placement's search is imported by the placement process, not with the window.
if TYPE_CHECKING:
    from paak.placement import Candidate

DRAG_COMMAND = 1  # QUndoCommand id: consecutive updates of one drag merge into one undo step
NUDGE_COMMAND = DRAG_COMMAND + 1  # nudges given one gesture number merge into one undo step

Method = tuple[Config, KeyframeWeights]  # the settings an actor's method weights were computed with, and the weights


class SetWeights(QUndoCommand):
    """Replace an actor's weights in use; drags of one gesture merge.

    A change of method or lambda also carries the (config, method weights) pairs before and after, so
    that undo brings back the method that the restored weights came from."""

    def __init__(self, apply: Callable[[Actor, np.ndarray, Method | None], None], actor: Actor, before: np.ndarray,
                 after: np.ndarray, text: str, gesture: int | None = None,
                 methods: tuple[Method, Method] | None = None) -> None:
        super().__init__(text)
        self.apply, self.actor, self.gesture, self.methods = apply, actor, gesture, methods
        self.before, self.after = before.copy(), after.copy()

    def id(self) -> int:
        return DRAG_COMMAND if self.gesture is not None else -1

    def mergeWith(self, other: QUndoCommand) -> bool:
        if not isinstance(other, SetWeights) or other.gesture != self.gesture or other.actor is not self.actor:
            return False
        self.after = other.after
        return True

    def redo(self) -> None:
        self.apply(self.actor, self.after, None if self.methods is None else self.methods[1])

    def undo(self) -> None:
        self.apply(self.actor, self.before, None if self.methods is None else self.methods[0])


class ActorPresence(QUndoCommand):
    """An actor added to the session (or removed from it, ``adding`` False); undo does the other."""

    def __init__(self, insert: Callable[[Actor, int], None], take: Callable[[Actor], None], actor: Actor, index: int,
                 adding: bool, text: str) -> None:
        super().__init__(text)
        self.insert, self.take, self.actor, self.index, self.adding = insert, take, actor, index, adding

    def redo(self) -> None:
        self.insert(self.actor, self.index) if self.adding else self.take(self.actor)

    def undo(self) -> None:
        self.take(self.actor) if self.adding else self.insert(self.actor, self.index)


class SetActorField(QUndoCommand):
    """An actor's name, lock or start frame."""

    def __init__(self, set_field: Callable[[Actor, str, object], None], actor: Actor, name: str, before: object,
                 after: object, text: str) -> None:
        super().__init__(text)
        self.set_field, self.actor, self.name, self.before, self.after = set_field, actor, name, before, after

    def redo(self) -> None:
        self.set_field(self.actor, self.name, self.after)

    def undo(self) -> None:
        self.set_field(self.actor, self.name, self.before)


class SetCandidate(QUndoCommand):
    """The chosen placement of an actor moved by hand (a nudge); nudges of one gesture merge."""

    def __init__(self, set_candidate: Callable[[Actor, Candidate], None], actor: Actor, before: Candidate,
                 after: Candidate, gesture: int | None) -> None:
        super().__init__(f"Move {actor.name}")
        self.set_candidate, self.actor, self.before, self.after = set_candidate, actor, before, after
        self.gesture = gesture

    def id(self) -> int:
        return NUDGE_COMMAND if self.gesture is not None else -1

    def mergeWith(self, other: QUndoCommand) -> bool:
        if not isinstance(other, SetCandidate) or other.actor is not self.actor or other.gesture != self.gesture:
            return False
        self.after = other.after
        return True

    def redo(self) -> None:
        self.set_candidate(self.actor, self.after)

    def undo(self) -> None:
        self.set_candidate(self.actor, self.before)


class SetExclusions(QUndoCommand):
    """The session's excluded areas replaced (an object or an area excluded, or all cleared)."""

    def __init__(self, set_exclusions: Callable[[list], None], before: list, after: list, text: str) -> None:
        super().__init__(text)
        self.set_exclusions, self.before, self.after = set_exclusions, list(before), list(after)

    def redo(self) -> None:
        self.set_exclusions(self.after)

    def undo(self) -> None:
        self.set_exclusions(self.before)


class SetLabels(QUndoCommand):
    """The session's class corrections replaced (a picked object's class set); the scene is read again with them."""

    def __init__(self, set_labels: Callable[[dict], object], before: dict, after: dict, text: str) -> None:
        super().__init__(text)
        self.set_labels, self.before, self.after = set_labels, dict(before), dict(after)

    def redo(self) -> None:
        self.set_labels(self.after)

    def undo(self) -> None:
        self.set_labels(self.before)
