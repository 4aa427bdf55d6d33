"""Top-down drawings show the room, its furniture, its people and paths where they are."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from planit.world.draw import OBJECT_COLOURS, TRAJECTORY_COLOURS, draw_environment, write_png
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import ObjectType
from tests.world_fixtures import base_spec


def _pixels_of(image: np.ndarray, colour: tuple[int, int, int]) -> int:
    return int((np.abs(image.astype(int) - np.array(colour)).sum(axis=-1) < 8).sum())


def test_drawing_shows_what_is_in_the_room(tmp_path: Path) -> None:
    spec = EnvironmentSpec.model_validate(base_spec())
    path = np.array([[0.8, 0.8, 0, 0], [3.0, 2.8, 0, 5], [5.0, 4.2, 0, 10]], dtype=float)
    image = draw_environment(spec, [path], px_per_m=100)
    # 6 m x 5 m at 100 px/m plus margins and the title band.
    assert image.shape == (5 * 100 + 2 * 50 + 40, 6 * 100 + 2 * 50, 3)
    assert _pixels_of(image, OBJECT_COLOURS[ObjectType.sofa]) > 0.8 * 2.0 * 0.9 * 100 * 100 * 0.5
    assert _pixels_of(image, TRAJECTORY_COLOURS[0]) > 300
    without = draw_environment(spec, [], px_per_m=100)
    assert _pixels_of(without, TRAJECTORY_COLOURS[0]) == 0

    out = tmp_path / "room.png"
    write_png(image, out)
    decoded = cv2.imread(str(out))
    assert decoded is not None
    assert np.array_equal(decoded, image)
