"""The ROS map_server map round-trips: read back as map_server reads it, with the YAML's
resolution and origin, it gives the JSON cost map's grid to within one level."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Iterator

import numpy as np
import pytest
import yaml
from fastapi.testclient import TestClient

from app.db import SessionFactory
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from planit.planning.ros_map import (
    FREE_THRESH,
    MAX_LEVEL,
    OCCUPIED_THRESH,
    read_pgm,
    read_ros_map,
    to_ros_map,
)
from planit.world.geometry import points_in_polygon
from planit.world.spec import EnvironmentSpec
from tests.research_fixtures import (
    l_shaped_spec,
    research_app,
    room_spec,
    seed_rooms,
    store_model,
)


@pytest.fixture
def client(settings: Settings, session_factory: SessionFactory) -> Iterator[TestClient]:
    seed_rooms(session_factory)
    store_model(session_factory, REFERENCE_PARAMS)
    with TestClient(research_app(settings)) as test_client:
        yield test_client


def nav2_occupancy(grey: np.ndarray, free: float, occupied: float) -> np.ndarray:
    """nav2_map_server's map_io, ``mode: scale``, ``negate: 0``, for an opaque image."""
    occ = 1.0 - grey / 255.0
    scaled = np.rint((occ - free) / (occupied - free) * 100.0)
    return np.where(occ > occupied, 100, np.where(occ < free, 0, scaled)).astype(int)


def test_levels_survive_map_servers_scale_mode() -> None:
    cost = np.vstack([np.linspace(0.0, 2.0, 200).reshape(10, 20), np.zeros((1, 20))])
    inside = np.ones_like(cost, dtype=bool)
    inside[-1, :3] = False
    ros = to_ros_map("m", cost, inside, np.array([1.0, -2.0]), 0.1, scale=2.0)
    grey = read_pgm(ros.pgm)
    assert grey.shape == (13, 22)  # a one-cell wall all round
    occupancy = nav2_occupancy(grey, FREE_THRESH, OCCUPIED_THRESH)[::-1][1:-1, 1:-1]
    expected = np.rint(cost / 2.0 * MAX_LEVEL)
    np.testing.assert_array_equal(occupancy[inside], expected[inside])
    assert (occupancy[~inside] == 100).all()
    assert set(np.unique(occupancy[inside])) == set(range(MAX_LEVEL + 1))  # every level used
    walls = nav2_occupancy(grey, FREE_THRESH, OCCUPIED_THRESH)
    assert (walls[0] == 100).all()
    assert (walls[-1] == 100).all()
    assert (walls[:, 0] == 100).all()
    assert (walls[:, -1] == 100).all()
    meta = yaml.safe_load(ros.yaml)
    assert meta["mode"] == "scale"
    assert meta["negate"] == 0
    assert meta["origin"] == [0.9, -2.1, 0.0]
    assert meta["free_thresh"] == FREE_THRESH
    assert meta["occupied_thresh"] == OCCUPIED_THRESH


def test_a_bad_map_name_is_refused() -> None:
    with pytest.raises(ValueError, match="file name"):
        to_ros_map("../x", np.zeros((2, 2)), np.ones((2, 2), bool), np.zeros(2), 0.1, 1.0)


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/api/v1/environments/room-a/costmap", None),
        ("/api/v1/costmap", {"environment": l_shaped_spec()}),
    ],
)
def test_ros_map_round_trips_to_the_json_grid(
    client: TestClient, path: str, body: dict[str, object] | None
) -> None:
    resolution = 0.05

    def get(fmt: str) -> bytes:
        if body is None:
            response = client.get(path, params={"resolution": resolution, "format": fmt})
        else:
            response = client.post(path, json={**body, "resolution": resolution, "format": fmt})
        assert response.status_code == 200, response.text
        return response.content

    grid = json.loads(get("json"))
    archive = zipfile.ZipFile(io.BytesIO(get("ros")))
    name = grid["environment_id"]
    assert sorted(archive.namelist()) == [f"{name}.pgm", f"{name}.yaml"]
    yaml_text = archive.read(f"{name}.yaml").decode()
    meta = yaml.safe_load(yaml_text)
    assert meta["image"] == f"{name}.pgm"
    assert meta["resolution"] == resolution
    ros = read_ros_map(archive.read(f"{name}.pgm"), yaml_text)
    cost = np.array(grid["cost"])
    h, w = cost.shape
    assert ros.cost.shape == (h + 2, w + 2)
    # Each JSON cell's centre, located in the ROS map by the YAML's origin and resolution.
    ys = grid["origin"][1] + (np.arange(h) + 0.5) * grid["resolution"]
    xs = grid["origin"][0] + (np.arange(w) + 0.5) * grid["resolution"]
    rows = np.floor((ys - ros.origin[1]) / ros.resolution).astype(int)
    cols = np.floor((xs - ros.origin[0]) / ros.resolution).astype(int)
    read_back = ros.cost[np.ix_(rows, cols)]
    lethal = ros.lethal[np.ix_(rows, cols)]
    # Lethal exactly where a cell's centre is off the room's floor (or on a wall).
    room = room_spec(name) if body is None else body["environment"]  # seed_rooms: room_spec
    floor = EnvironmentSpec.model_validate(room).room.polygon
    centres = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    inside = points_in_polygon(centres, floor).reshape(h, w)
    assert not (lethal & inside).any()
    np.testing.assert_array_equal(lethal, ~inside)
    one_level = grid["max_cost"] / MAX_LEVEL
    np.testing.assert_allclose(read_back[~lethal], cost[~lethal], atol=one_level, rtol=0)
    # Half a level from the quantisation, and the JSON's rounding to 1e-6.
    assert np.abs(read_back[~lethal] - cost[~lethal]).max() <= one_level / 2 + 1e-6
    assert grid["max_cost"] > 0
    assert (read_back[~lethal] > 0).any()
    # The wall around it is lethal.
    assert ros.lethal[0].all()
    assert ros.lethal[-1].all()
    assert ros.lethal[:, 0].all()
    assert ros.lethal[:, -1].all()
    if body is not None:
        assert lethal.any()  # the L's missing corner
