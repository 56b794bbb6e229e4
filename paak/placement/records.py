"""The search's plain data: its settings in, candidates, progress and results out, and its cancellation.

Without the search's modules: the application's window reads and sends these while the search runs in another
process.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class Cancelled(Exception):  # noqa: N818 (a cancellation, not an error)
    """The search was cancelled through its ``cancel`` callable."""


@dataclass(frozen=True)
class SearchSettings:
    """How hard the search looks: candidate grid, subsets of frames and points per pass, refinement, seed.

    Distances in metres, angles in degrees; counts of frames, points, candidates and iterations."""

    grid_step: float = 0.2  # metres between candidate positions
    yaws: int = 12  # every 30 degrees
    seeds: int = 10  # candidates refined
    iterations: int = 60  # Adam steps of the refinement
    # (iteration, seeds): from that iteration on only the best so many seeds keep refining, the others stay where
    # they are (still candidates). The winner ranked at most 5th at iteration 20 and 3rd at 40 on the validation
    # cases, and the refinement costs in proportion to the seeds it moves.
    narrowing: tuple[tuple[int, int], ...] = ((20, 5), (40, 3))
    # A rough first look at every grid and object-anchored candidate on fewer frames and points; only the best
    # ``screened_share`` of each kind is scored by the coarse pass (its cost is per point, so most of the search's).
    screen_frames: int = 4
    screen_vertices: int = 48
    screen_contacts: int = 48
    screen_bone_stride: int = 4
    screen_sphere_stride: int = 4
    screened_share: float = 0.25
    coarse_frames: int = 8
    coarse_vertices: int = 96  # free (non-contact) vertices kept in the coarse pass
    coarse_contacts: int = 96  # contact vertices kept in the coarse pass
    coarse_bone_stride: int = 2  # every second point along the bones in the coarse pass (5 cm apart)
    coarse_sphere_stride: int = 2  # every second body sphere against other actors in the coarse pass (10 cm)
    refine_frames: int = 16
    refine_vertices: int = 256
    refine_contacts: int = 256
    local_leaders: int = 40  # candidates whose neighbourhood is scored at half steps
    anchored_leaders: int = 10  # object-anchored candidates among them, at least
    anchored_seeds: int = 4  # object-anchored candidates among the seeds, at least (when there are any)
    learning_rate: float = 0.02  # Adam's, on metres and radians
    duplicate_distance: float = 0.3  # metres: closer candidates with similar yaw are one
    duplicate_yaw_deg: float = 45.0
    seed: int = 0  # shifts the grid's phase and seeds the anchors' sampling: the same seed gives the same result
    # (translation [3] metres, yaw radians): refine this placement only, no search ("Refine from here" after a
    # designer moved the body by hand)
    refine_from: tuple[tuple[float, float, float], float] | None = None
    # (x_min, y_min, x_max, y_max) metres: only candidates whose anchor (the weighted pelvis) starts in this box
    # ("Place on" a piece of furniture and its surroundings); the refinement may slide a little past it
    region: tuple[float, float, float, float] | None = None
    # (x_min, y_min, x_max, y_max) boxes, metres: areas the body may not enter in any frame (a walkway kept clear,
    # an object left alone); candidates that would are not tried, and refined ones that slid in rank last
    exclude: tuple[tuple[float, float, float, float], ...] = ()


@dataclass(frozen=True)
class Candidate:
    """One placement: world = Rz(yaw) @ clip + translation (design 2), and its energy E (dimensionless)."""

    translation: np.ndarray  # [3] float64 tau, metres
    yaw: float  # radians about world z through the clip's origin
    energy: float

    @property
    def yaw_deg(self) -> float:
        """The yaw in degrees."""
        return float(np.degrees(self.yaw))

    @property
    def transform(self) -> np.ndarray:
        """4x4 matrix mapping clip coordinates to world coordinates."""
        return placement_matrix(self.translation, self.yaw)


@dataclass(frozen=True)
class Progress:
    """One report from the search, for a progress bar or a live view."""

    phase: str  # "score" or "refine"
    candidates_scored: int
    candidates_total: int
    seed: int  # index of the seed being refined (-1 while scoring)
    iteration: int
    best: Candidate | None
    iterations: int = 1  # of the refinement

    @property
    def fraction(self) -> float:
        """How much of the search is done, in [0, 1]: scoring the first half, refining the second; it never
        goes back (the scoring total counts the local pass's candidates from the start)."""
        if self.phase == "score":
            return 0.5 * self.candidates_scored / max(self.candidates_total, 1)
        return 0.5 + 0.5 * min((self.iteration + 1) / max(self.iterations, 1), 1.0)


@dataclass(frozen=True)
class SearchResult:
    """The refined seeds, best first, with seconds spent scoring (``search``) and refining (``refine``)."""

    best: Candidate
    candidates: list[Candidate]  # the refined seeds, lowest energy first
    timings_s: dict[str, float] = field(default_factory=dict)


def placement_matrix(translation: np.ndarray, yaw: float) -> np.ndarray:
    """world = Rz(yaw) @ v + translation, as a 4x4 matrix."""
    c, s = np.cos(yaw), np.sin(yaw)
    matrix = np.eye(4)
    matrix[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    matrix[:3, 3] = translation
    return matrix
