"""A fixed three-quarter camera per room, and projecting world points into its image."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planit.world.geometry import FloatArray
from planit.world.spec import EnvironmentSpec

#: Looking down at this angle from horizontal, degrees.
ELEVATION_DEG = 52.0
#: Vertical field of view, degrees.
FOV_DEG = 45.0
#: The room must fill at most this share of the frame, so nothing touches the edge.
FILL = 0.94


@dataclass(frozen=True)
class Camera:
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    width: int
    height: int
    fov_deg: float = FOV_DEG
    near: float = 0.1
    far: float = 40.0

    def view_matrix(self) -> FloatArray:
        """4x4 world-to-camera (OpenGL convention, camera looks down -z)."""
        eye, target = np.array(self.eye), np.array(self.target)
        forward = target - eye
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = right, up, -forward
        m[:3, 3] = -m[:3, :3] @ eye
        return m

    def projection_matrix(self) -> FloatArray:
        f = 1.0 / math.tan(math.radians(self.fov_deg) / 2)
        aspect = self.width / self.height
        n, fa = self.near, self.far
        return np.array(
            [
                [f / aspect, 0, 0, 0],
                [0, f, 0, 0],
                [0, 0, (fa + n) / (n - fa), 2 * fa * n / (n - fa)],
                [0, 0, -1, 0],
            ]
        )

    def gl_matrices(self) -> tuple[list[float], list[float]]:
        """View and projection as the column-major lists pybullet takes."""
        return (
            self.view_matrix().T.reshape(-1).tolist(),
            self.projection_matrix().T.reshape(-1).tolist(),
        )

    def project(self, points: FloatArray) -> FloatArray:
        """Pixel coordinates (u right, v down) of world points (N, 3) -> (N, 2)."""
        pts = np.column_stack([np.asarray(points, dtype=float), np.ones(len(points))])
        clip = (self.projection_matrix() @ self.view_matrix() @ pts.T).T
        ndc = clip[:, :3] / clip[:, 3:4]
        u = (ndc[:, 0] + 1) / 2 * self.width
        v = (1 - ndc[:, 1]) / 2 * self.height
        return np.column_stack([u, v])


#: Directions the camera may look from (degrees, counter-clockwise from +x): one
#: a little off each wall's normal, so the view is three-quarter, never square-on.
AZIMUTHS_DEG = (-110.0, -20.0, 70.0, 160.0)


def default_azimuth(spec: EnvironmentSpec) -> float:
    """From the south, or the west when the room is deeper than wide: the longer side
    runs across the image."""
    x0, y0, x1, y1 = spec.room.bounds
    return AZIMUTHS_DEG[0] if (x1 - x0) >= (y1 - y0) else AZIMUTHS_DEG[3]


def room_camera(
    spec: EnvironmentSpec,
    width: int,
    height: int,
    *,
    azimuth_deg: float | None = None,
    ceiling_m: float = 1.0,
) -> Camera:
    """Look at the room from above one side, close enough that it fills the frame.

    Everything from the floor to ``ceiling_m`` stays inside the frame.
    """
    x0, y0, x1, y1 = spec.room.bounds
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.4])
    azimuth = math.radians(default_azimuth(spec) if azimuth_deg is None else azimuth_deg)
    elevation = math.radians(ELEVATION_DEG)
    direction = np.array(
        [
            math.cos(elevation) * math.cos(azimuth),
            math.cos(elevation) * math.sin(azimuth),
            math.sin(elevation),
        ]
    )
    corners = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (0.0, ceiling_m)])
    distance = 2.0
    while distance < 40.0:
        eye = centre + direction * distance
        camera = Camera(tuple(eye.tolist()), tuple(centre.tolist()), width, height)
        uv = camera.project(corners)
        margin_u = width * (1 - FILL) / 2
        margin_v = height * (1 - FILL) / 2
        if (
            (uv[:, 0] >= margin_u).all()
            and (uv[:, 0] <= width - margin_u).all()
            and (uv[:, 1] >= margin_v).all()
            and (uv[:, 1] <= height - margin_v).all()
        ):
            return camera
        distance += 0.1
    return camera
