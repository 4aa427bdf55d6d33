"""Per-point work over rooms and pictures in bounded memory, whatever their size: the floor
mask (points x outline edges), the cost of many points (points x instances) and the
drawings (pixels). Each is chunked or capped; the results do not depend on the chunks."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from planit.affordance import heatmaps, model
from planit.affordance.features import instances_of
from planit.affordance.params import REFERENCE_PARAMS
from planit.world import draw, geometry
from planit.world.spec import MAX_OUTLINE_VERTICES, EnvironmentSpec
from tests.world_fixtures import base_spec


def naive_points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """The even-odd rule, one point and one edge at a time."""
    inside = []
    for x, y in points:
        crossings = 0
        for (x0, y0), (x1, y1) in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
            if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
                crossings += 1
        inside.append(crossings % 2 == 1)
    return np.array(inside)


def star(n_vertices: int) -> np.ndarray:
    """A star-shaped polygon round (5, 5), radii alternating 4 and 2 m: (V, 2)."""
    k = np.arange(n_vertices)
    radius = np.where(k % 2 == 0, 4.0, 2.0)
    angle = 2 * np.pi * k / n_vertices
    return np.stack([5 + radius * np.cos(angle), 5 + radius * np.sin(angle)], axis=1)


@pytest.mark.parametrize("chunk_pairs", [1, 7, 64, geometry.POLYGON_CHUNK_PAIRS])
def test_points_in_polygon_is_the_even_odd_rule_in_any_chunks(
    monkeypatch: pytest.MonkeyPatch, chunk_pairs: int
) -> None:
    monkeypatch.setattr(geometry, "POLYGON_CHUNK_PAIRS", chunk_pairs)
    polygon = star(24)
    points = np.random.default_rng(0).uniform(0, 10, size=(500, 2))
    got = geometry.points_in_polygon(points, polygon)
    np.testing.assert_array_equal(got, naive_points_in_polygon(points, polygon))
    assert 50 < got.sum() < 450  # both sides are exercised


def test_a_floor_mask_of_the_largest_outline_takes_megabytes_not_gigabytes() -> None:
    # 250,000 cells (the anonymous cost map's cap) against the largest outline: before the
    # chunks, each of several (cells, vertices) float64 temporaries was 512 MB.
    polygon = star(MAX_OUTLINE_VERTICES)
    axis = np.linspace(0, 10, 500)
    cells = np.stack(np.meshgrid(axis, axis), axis=-1).reshape(-1, 2)
    tracemalloc.start()
    try:
        inside = geometry.points_in_polygon(cells, polygon)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert inside.any()
    assert peak < 100 * 2**20, f"{peak / 2**20:.0f} MB"


def test_cost_map_does_not_depend_on_its_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = EnvironmentSpec.model_validate(base_spec())
    instances = instances_of(spec)
    points = np.random.default_rng(1).uniform(0, 5, size=(333, 2))
    whole = model.cost_map(points, instances, REFERENCE_PARAMS)
    monkeypatch.setattr(model, "COST_MAP_CHUNK_PAIRS", 5)
    np.testing.assert_array_equal(model.cost_map(points, instances, REFERENCE_PARAMS), whole)
    assert (whole > 0).any()


def test_a_huge_room_is_drawn_at_a_scale_that_keeps_its_pixels_bounded() -> None:
    spec_doc = base_spec()
    spec_doc["room"]["outline"] = [[0, 0], [90, 0], [90, 80], [0, 80]]
    spec = EnvironmentSpec.model_validate(spec_doc)
    scale = draw.drawing_scale(spec, 80)
    assert scale == pytest.approx(math.sqrt(draw.MAX_DRAWING_PIXELS / (90 * 80)))
    picture = heatmaps.room_cost_map(spec, instances_of(spec), REFERENCE_PARAMS)
    floor_box = (picture.shape[0] - 2 * draw.MARGIN_PX - draw.HEADER_PX) * (
        picture.shape[1] - 80 - 2 * draw.MARGIN_PX
    )
    assert floor_box <= draw.MAX_DRAWING_PIXELS * 1.01
    # The mask and the drawing agree on where the floor is: a pixel at (45, 40) m.
    coords, inside = draw.metres_of_pixels(spec, picture.shape[:2], 80)
    row = round(draw.MARGIN_PX + draw.HEADER_PX + (80 - 40) * scale)
    col = round(draw.MARGIN_PX + 45 * scale)
    np.testing.assert_allclose(coords[row, col], [45, 40], atol=1 / scale)
    assert inside[row, col]
    # A room of ordinary size keeps the scale it asked for.
    assert draw.drawing_scale(EnvironmentSpec.model_validate(base_spec()), 80) == 80


def test_an_outline_of_more_than_the_largest_is_refused() -> None:
    spec_doc = base_spec()
    spec_doc["room"]["outline"] = star(MAX_OUTLINE_VERTICES + 2).tolist()
    with pytest.raises(ValueError, match=f"at most {MAX_OUTLINE_VERTICES} items"):
        EnvironmentSpec.model_validate(spec_doc)
