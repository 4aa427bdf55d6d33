"""The learned cost for researchers: of waypoints, and as cost maps in four formats.

Every number comes from :mod:`planit.planning.costmap` and
:mod:`planit.evaluation.learned`, so the API says exactly what the library says.
Cost maps are immutable for (room, model version, resolution) and are kept in
the app's :class:`~app.services.research.ResearchCache`, the grid and each
encoding once computed.
"""

from __future__ import annotations

import hashlib
import io
import math
from dataclasses import dataclass

import cv2
import numpy as np

from app.schemas.research import (
    CostMapFormat,
    CostMapOut,
    CostOut,
    InstanceOut,
    TrajectoryCostsOut,
)
from app.services.errors import Invalid
from app.services.research import ResearchCache
from planit.affordance.params import AffordanceParams
from planit.evaluation.learned import AGGREGATIONS, Aggregation, aggregate
from planit.planning.costmap import (
    check_resolution,
    grid_centres,
    grid_shape,
    room_instances,
    waypoint_costs,
)
from planit.planning.ros_map import to_ros_map
from planit.world import geometry
from planit.world.spec import EnvironmentSpec

#: Below this share of the map's largest cost a cell has nobody to blame (``responsible`` -1).
NEGLIGIBLE_SHARE_OF_MAX = 1e-3
#: Decimal places of the JSON cost map: far below any cost a person notices (the densities
#: are O(0.1-1)); it keeps the document short.
JSON_DECIMALS = 6
#: Grey of cells outside the room in the PNG (BGR).
OUTSIDE_BGR = (90, 90, 90)

MEDIA_TYPES = {
    CostMapFormat.json: "application/json",
    CostMapFormat.png: "image/png",
    CostMapFormat.npy: "application/octet-stream",
    CostMapFormat.ros: "application/zip",
}


def instances_out(spec: EnvironmentSpec, params: AffordanceParams) -> list[InstanceOut]:
    """The room's instances in :func:`planit.affordance.features.instances_of`'s order."""
    out = [
        InstanceOut(index=i, activity=a.id, type=a.type.value, human=a.human, target=a.target)
        for i, a in enumerate(spec.activities)
    ]
    if params.presence:
        out += [
            InstanceOut(
                index=len(spec.activities) + j,
                activity=f"presence of {h.id}",
                type="presence",
                human=h.id,
                target=None,
            )
            for j, h in enumerate(spec.humans)
        ]
    return out


def score_waypoints(
    spec: EnvironmentSpec,
    environment_id: str,
    version_id: int,
    params: AffordanceParams,
    waypoints: list[list[float]],
    aggregation: Aggregation,
) -> CostOut:
    """Each waypoint's cost and responsibilities, and the trajectory's cost every way."""
    points = np.array([w[:2] for w in waypoints], dtype=float)
    at = waypoint_costs(points, spec, params)
    instances = room_instances(spec, params)
    area = geometry.polygon_area(spec.room.polygon)
    # The same numbers as trajectory_cost(points, ...) for each aggregation, from one c.
    totals = {how: aggregate(at.cost, instances, params, how, area=area) for how in AGGREGATIONS}
    return CostOut(
        environment_id=environment_id,
        model_version=version_id,
        instances=instances_out(spec, params),
        cost=at.cost.tolist(),
        planning_cost=at.planning_cost.tolist(),
        responsibilities=at.responsibilities.tolist(),
        aggregation=aggregation,
        trajectory_cost=totals[aggregation],
        trajectory_costs=TrajectoryCostsOut(**totals),
    )


@dataclass(frozen=True)
class CostMap:
    """A room's cost map with who is responsible for each cell (grid: planit.planning.costmap)."""

    environment_id: str
    model_version: int
    origin: np.ndarray  # (2,)
    resolution: float
    cost: np.ndarray  # (H, W) c(t | E); 0 outside
    inside: np.ndarray  # (H, W) bool
    responsible: np.ndarray  # (H, W) int, -1: nobody (negligible, or outside)
    instances: list[InstanceOut]

    @property
    def nbytes(self) -> int:
        return int(self.cost.nbytes + self.inside.nbytes + self.responsible.nbytes)

    @property
    def max_cost(self) -> float:
        return float(self.cost.max()) if self.cost.size else 0.0


def compute_costmap(
    spec: EnvironmentSpec,
    environment_id: str,
    version_id: int,
    params: AffordanceParams,
    resolution: float,
) -> CostMap:
    """The grid of :func:`planit.planning.costmap.cost_grid`, with each cell's responsible."""
    try:
        check_resolution(spec, resolution)
    except ValueError as exc:
        raise Invalid(str(exc), field="resolution") from exc
    x0, y0, _, _ = spec.room.bounds
    origin = np.array([x0, y0])
    shape = grid_shape(spec, resolution)
    centres = grid_centres(origin, resolution, shape).reshape(-1, 2)
    inside = geometry.points_in_polygon(centres, spec.room.polygon)
    cost = np.zeros(len(centres))
    responsible = np.full(len(centres), -1, dtype=np.int64)
    if inside.any():
        at = waypoint_costs(centres[inside], spec, params)
        cost[inside] = at.cost
        if at.responsibilities.shape[1]:
            biggest = at.cost.max()
            blamed = at.cost >= NEGLIGIBLE_SHARE_OF_MAX * biggest if biggest > 0 else at.cost > 0
            who = np.argmax(at.responsibilities, axis=1)
            responsible[inside] = np.where(blamed, who, -1)
    return CostMap(
        environment_id,
        version_id,
        origin,
        resolution,
        cost.reshape(shape),
        inside.reshape(shape),
        responsible.reshape(shape),
        instances_out(spec, params),
    )


def costmap_json(cm: CostMap) -> bytes:
    return (
        CostMapOut(
            environment_id=cm.environment_id,
            model_version=cm.model_version,
            origin=cm.origin.tolist(),
            resolution=cm.resolution,
            width=cm.cost.shape[1],
            height=cm.cost.shape[0],
            cost=np.round(cm.cost, JSON_DECIMALS).tolist(),
            max_cost=cm.max_cost,
            instances=cm.instances,
            responsible=cm.responsible.tolist(),
        )
        .model_dump_json()
        .encode()
    )


def costmap_png(cm: CostMap) -> bytes:
    """Viridis from 0 (dark) to the map's largest cost (yellow), +y up, outside grey."""
    scale = cm.max_cost if cm.max_cost > 0 else 1.0
    grey = np.clip(np.rint(cm.cost / scale * 255), 0, 255).astype(np.uint8)
    image = cv2.applyColorMap(grey, cv2.COLORMAP_VIRIDIS)
    image[~cm.inside] = OUTSIDE_BGR
    ok, data = cv2.imencode(".png", np.ascontiguousarray(image[::-1]))
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise RuntimeError("PNG encoding failed")
    return data.tobytes()


def costmap_npy(cm: CostMap) -> bytes:
    """``numpy.save`` of the cost, float32 (H, W), row 0 = lowest y, 0 outside the room."""
    buffer = io.BytesIO()
    np.save(buffer, cm.cost.astype(np.float32), allow_pickle=False)
    return buffer.getvalue()


def costmap_ros(cm: CostMap) -> bytes:
    """A zip of ``NAME.pgm`` and ``NAME.yaml`` (planit.planning.ros_map), NAME the room's id."""
    scale = cm.max_cost if cm.max_cost > 0 else 1.0
    return to_ros_map(cm.environment_id, cm.cost, cm.inside, cm.origin, cm.resolution, scale).zip()


ENCODERS = {
    CostMapFormat.json: costmap_json,
    CostMapFormat.png: costmap_png,
    CostMapFormat.npy: costmap_npy,
    CostMapFormat.ros: costmap_ros,
}


def spec_key(spec: EnvironmentSpec) -> str:
    """The cache key of an inline room: its content, so two rooms sharing an id never mix."""
    return "sha256:" + hashlib.sha256(spec.model_dump_json().encode()).hexdigest()


def costmap_bytes(
    cache: ResearchCache,
    room_key: str,
    spec: EnvironmentSpec,
    environment_id: str,
    version_id: int,
    params: AffordanceParams,
    resolution: float,
    fmt: CostMapFormat,
) -> bytes:
    """The encoded cost map, from the cache when it was made before."""
    if not math.isfinite(resolution):
        raise Invalid("resolution must be a finite number", field="resolution")
    key_base = (room_key, version_id, round(resolution, 9))
    encoded = cache.costmaps.get((*key_base, fmt.value))
    if isinstance(encoded, bytes):
        return encoded
    cm = cache.costmaps.get((*key_base, "grid"))
    if not isinstance(cm, CostMap):
        cm = compute_costmap(spec, environment_id, version_id, params, resolution)
        cache.costmaps.put((*key_base, "grid"), cm)
    encoded = ENCODERS[fmt](cm)
    cache.costmaps.put((*key_base, fmt.value), encoded)
    return encoded
