"""The admin's manipulation scenes pages (``/admin/scenes``), on the real app, a real
database and a real login: the list's counts, a scene's objects, people and paths, and its
learned cost as a heat cloud decoded back with opencv."""

from __future__ import annotations

import re
from collections.abc import Iterator

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.db import SessionFactory, transaction
from app.models import Video
from app.schemas.manipulation import MAX_HEAT_CLOUD_CELLS
from app.services import admin_scenes, manipulation
from app.services.manipulation_views import grid_shape
from app.settings import Settings
from planit.manipulation.heatcloud import cloud_image, cost_grid
from planit.manipulation.simulator import TRUE_PARAMS
from tests.admin_fixtures import logged_in
from tests.crowd_fixtures import add_annotator, add_submission
from tests.manipulation_fixtures import reachable_carry, reachable_scene, store_manipulation_model
from tests.research_fixtures import seed_rooms

SCENE = "knife-0"


@pytest.fixture
def scenes(session_factory: SessionFactory) -> None:
    """Navigation rooms; a knife scene with two paths (the first rendered, labelled twice)
    and a glass scene without paths."""
    seed_rooms(session_factory)
    with transaction(session_factory) as session:
        manipulation.add_scene(session, reachable_scene("knife", scene_id=SCENE), seed=3)
        manipulation.add_paths(session, SCENE, [reachable_carry(), reachable_carry(1.0)], seed=3)
        manipulation.add_scene(
            session, reachable_scene("glass_of_water", scene_id="glass-0"), seed=None
        )
        session.add(
            Video(
                trajectory_id=f"{SCENE}-t00",
                path=f"videos/{SCENE}-t00.webm",
                fps=10.0,
                duration_s=2.0,
                n_frames=21,
                width=160,
                height=120,
                codec="vp9",
                size_bytes=1,
                sha256="0" * 64,
            )
        )
    for name in ("a", "b"):
        annotator = add_annotator(session_factory, name)
        add_submission(session_factory, annotator, f"{SCENE}-t00", [(0.0, 2.0, "bad")])


@pytest.fixture
def client(settings: Settings, scenes: None) -> Iterator[TestClient]:
    with logged_in(settings) as test_client:
        yield test_client


def test_the_list_counts_each_scenes_paths_videos_and_labels(client: TestClient) -> None:
    html = client.get("/admin/scenes").text
    assert "2 scenes, page 1 of 1." in html
    assert 'href="/admin/scenes" aria-current="page">Scenes<' in html
    row = re.search(rf'<tr id="scene-{SCENE}">(.*?)</tr>', html, re.S)
    assert row, html
    assert f'href="/admin/scenes/{SCENE}"' in row.group(1)
    assert "<td>knife</td>" in row.group(1)
    cells = dict(re.findall(r'data-col="(\w+)">(\d+)<', row.group(1)))
    assert cells == {
        "objects": "1",
        "people": "1",
        "trajectories": "2",
        "videos": "1",
        "labels": "2",
    }
    other = re.search(r'<tr id="scene-glass-0">(.*?)</tr>', html, re.S)
    assert other
    assert dict(re.findall(r'data-col="(\w+)">(\d+)<', other.group(1)))["trajectories"] == "0"
    # Navigation rooms are the environments pages' and not listed here.
    assert "room-a" not in html


def test_the_scene_page_lists_what_is_there_and_its_paths(client: TestClient) -> None:
    html = client.get(f"/admin/scenes/{SCENE}").text
    assert "Carried: a knife (sharp)" in html
    assert "<td>laptop</td><td>laptop</td><td>electronic, fragile</td>" in html
    assert "<td>p</td><td>person, seated</td><td>human_body, human_head</td>" in html
    first = re.search(rf'<li id="trajectory-{SCENE}-t00">(.*?)</li>', html, re.S)
    second = re.search(rf'<li id="trajectory-{SCENE}-t01">(.*?)</li>', html, re.S)
    assert first, html
    assert second, html
    assert f'href="/admin/trajectories/{SCENE}-t00"' in first.group(1)
    assert "rendered · 2 labels" in first.group(1)
    assert "no video yet · 0 labels" in second.group(1)
    # No manipulation model yet: no picture, and the page says what to do.
    assert "No manipulation model yet" in html
    assert client.get(f"/admin/scenes/{SCENE}/cloud.png").status_code == 404
    empty = client.get("/admin/scenes/glass-0").text
    assert "No paths yet" in empty


def test_the_heat_cloud_is_the_current_models_cost_in_the_scene(
    client: TestClient, session_factory: SessionFactory
) -> None:
    version = store_manipulation_model(session_factory, TRUE_PARAMS)
    html = client.get(f"/admin/scenes/{SCENE}").text
    assert f'src="/admin/scenes/{SCENE}/cloud.png?axis=x"' in html
    assert f'href="/models/heatcloud?scene={SCENE}"' in html
    assert f"model version {version}" in html
    assert f'href="/admin/scenes/{SCENE}?axis=-x#scene-cloud"' in html
    turned = client.get(f"/admin/scenes/{SCENE}", params={"axis": "-x"}).text
    assert f'src="/admin/scenes/{SCENE}/cloud.png?axis=-x"' in turned
    assert '<strong aria-current="true">-x</strong>' in turned
    pictures = {}
    for axis, vector in (("x", (1.0, 0.0, 0.0)), ("-x", (-1.0, 0.0, 0.0))):
        response = client.get(f"/admin/scenes/{SCENE}/cloud.png", params={"axis": axis})
        assert response.status_code == 200
        assert response.headers["content-type"] == "image/png"
        image = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
        assert image is not None
        assert image.shape == (520, 640, 3)
        # The library's picture of the same cost, pixel for pixel.
        scene = reachable_scene("knife", scene_id=SCENE)
        grid = cost_grid(scene, TRUE_PARAMS, vector, cell_m=admin_scenes.CLOUD_CELL_M)
        title = f"model v{version}, held axis {axis}: costliest 10% of reachable cells"
        assert np.array_equal(image, cloud_image(scene, grid, title=title))  # PNG is lossless
        pictures[axis] = image
    assert not np.array_equal(pictures["x"], pictures["-x"])  # the axis is the query's


def test_a_large_workspace_is_drawn_on_coarser_cells() -> None:
    scene = reachable_scene("knife").model_copy(
        update={"workspace": ((-10.0, -10.0, 0.8), (10.0, 10.0, 1.6))}
    )
    cell = admin_scenes.cloud_cell_m(scene)
    assert cell > admin_scenes.CLOUD_CELL_M
    nx, ny, nz = grid_shape(scene, cell)
    assert nx * ny * nz <= MAX_HEAT_CLOUD_CELLS
    nx, ny, nz = grid_shape(scene, cell / 2)
    assert nx * ny * nz > MAX_HEAT_CLOUD_CELLS  # the finest that fits
    assert admin_scenes.cloud_cell_m(reachable_scene("knife")) == admin_scenes.CLOUD_CELL_M


@pytest.mark.parametrize(
    ("path", "code"),
    [
        ("/admin/scenes/nope", 404),
        ("/admin/scenes/nope/cloud.png", 404),
        ("/admin/scenes/room-a", 404),  # a navigation room
        ("/admin/scenes/room-a/cloud.png", 404),
        ("/admin/scenes/..%2Fx", 404),
        ("/admin/scenes/" + "x" * 65, 422),
        (f"/admin/scenes/{SCENE}/cloud.png?axis=w", 422),
        (f"/admin/scenes/{SCENE}?axis=" + "x" * 200, 422),
        ("/admin/scenes?page=0", 422),
        ("/admin/scenes?page=100001", 422),
    ],
)
def test_scene_routes_refuse_bad_input(client: TestClient, path: str, code: int) -> None:
    assert client.get(path).status_code == code


def test_a_scene_is_not_an_environment_page(client: TestClient) -> None:
    response = client.get(f"/admin/environments/{SCENE}")
    assert response.status_code == 404
    assert f"/admin/scenes/{SCENE}" in response.text


def test_the_pages_need_an_admin(settings: Settings, scenes: None) -> None:
    from app.main import create_app

    with TestClient(create_app(settings), follow_redirects=False) as anonymous:
        for path in ("/admin/scenes", f"/admin/scenes/{SCENE}", f"/admin/scenes/{SCENE}/cloud.png"):
            response = anonymous.get(path)
            assert response.status_code in (303, 401), path
