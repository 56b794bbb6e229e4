"""The checks that a result computed in the background still belongs to the state it was computed for.

A task works on copies taken when it started; by the time its result arrives in the GUI thread the user may have
removed the actor, opened another clip or scene, chosen another candidate or changed the method. These say whether
the result still applies (it is dropped when not), and whether a placement was searched with what holds now.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from paak.pipeline import PreparedClip
from paak.session import Actor, Config, Session

if TYPE_CHECKING:
    from paak.placement import Candidate


def weighing(config: Config) -> tuple[str, float, float]:
    """The settings the method's weights depend on: weights computed with equal ones are current."""
    return config.method, config.lambda_s, config.lambda_m


def still_posed(session: Session, actor: Actor, prepared: PreparedClip | None) -> bool:
    """Whether a result for an actor's posed clip still applies: the actor is in the session with that clip."""
    return actor in session.actors and actor.prepared is prepared


def still_chosen(actor: Actor, index: int, candidate: Candidate) -> bool:
    """Whether a candidate measured as an actor's chosen one (``index``) still is."""
    return actor.chosen == index and bool(actor.candidates) and actor.candidates[index] is candidate


def placement_stale(actor: Actor, searched_with: tuple | None, exclude: list) -> bool:
    """Whether an actor's placement was searched with other settings, weights or excluded areas than now
    (``searched_with``: the excluded areas it was searched with, None when not known)."""
    return actor.placement_stale or (actor.placed and searched_with is not None and searched_with != tuple(exclude))
