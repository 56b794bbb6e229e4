"""An orbit camera around a target point, z up: orbit, pan, zoom and fit."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

MIN_ELEVATION, MAX_ELEVATION = -10.0, 89.0
MIN_DISTANCE, MAX_DISTANCE = 0.3, 100.0


@dataclass(frozen=True)
class OrbitCamera:
    """Eye on a sphere around ``target``: azimuth from +x towards +y, elevation above the horizon (degrees)."""

    target: tuple[float, float, float] = (0.0, 0.0, 0.8)
    distance: float = 6.0
    azimuth: float = -60.0
    elevation: float = 35.0
    fov: float = 50.0  # vertical field of view, degrees

    @property
    def eye(self) -> np.ndarray:
        """The camera position in the world."""
        return np.asarray(self.target) + self.distance * self.backward

    @property
    def backward(self) -> np.ndarray:
        """Unit vector from the target to the eye."""
        a, e = math.radians(self.azimuth), math.radians(self.elevation)
        return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit vectors of the image: backward (target to eye), right and up, in the world."""
        back = self.backward
        side = np.cross([0.0, 0.0, 1.0], back)
        side /= max(np.linalg.norm(side), 1e-9)
        return back, side, np.cross(back, side)

    def ray(self, x: float, y: float, aspect: float) -> tuple[np.ndarray, np.ndarray]:
        """The eye and the unit direction through a point of the image, ``x`` and ``y`` from -1 (left, bottom) to
        1 (right, top), for an image ``aspect`` (width / height) wide: the renderer's pinhole with vertical fov."""
        back, side, screen_up = self.axes()
        half = math.tan(math.radians(self.fov) / 2)
        direction = -back + x * half * aspect * side + y * half * screen_up
        return self.eye, direction / np.linalg.norm(direction)

    def project(self, point: np.ndarray, aspect: float) -> tuple[float, float]:
        """Where a world point shows in the image, as ``ray`` takes it (the inverse of ``ray``)."""
        back, side, screen_up = self.axes()
        offset = np.asarray(point, np.float64) - self.eye
        depth = -float(offset @ back)
        half = math.tan(math.radians(self.fov) / 2)
        return float(offset @ side) / (depth * half * aspect), float(offset @ screen_up) / (depth * half)

    def orbited(self, d_azimuth: float, d_elevation: float) -> OrbitCamera:
        """Turned around the target by the given degrees."""
        elevation = min(MAX_ELEVATION, max(MIN_ELEVATION, self.elevation + d_elevation))
        return replace(self, azimuth=(self.azimuth + d_azimuth) % 360.0, elevation=elevation)

    def panned(self, right: float, up: float) -> OrbitCamera:
        """Target (and eye) moved in the image plane by fractions of the view height."""
        _, side, screen_up = self.axes()
        extent = 2.0 * self.distance * math.tan(math.radians(self.fov) / 2)
        target = np.asarray(self.target) + extent * (-right * side - up * screen_up)
        return replace(self, target=tuple(float(v) for v in target))

    def zoomed(self, factor: float) -> OrbitCamera:
        """Distance multiplied by ``factor`` (below 1 moves closer)."""
        return replace(self, distance=min(MAX_DISTANCE, max(MIN_DISTANCE, self.distance * factor)))

    def fitted(self, lower: np.ndarray, upper: np.ndarray, aspect: float = 4 / 3) -> OrbitCamera:
        """Looking at the centre of a box from far enough that its bounding sphere fills the view."""
        centre = (np.asarray(lower) + np.asarray(upper)) / 2
        radius = max(float(np.linalg.norm(np.asarray(upper) - lower)) / 2, 0.2)
        half = math.radians(self.fov) / 2
        half = min(half, math.atan(math.tan(half) * aspect))
        return replace(self, target=tuple(float(v) for v in centre), distance=radius / math.sin(half))
