"""The learned cost for researchers: of waypoints, and as cost maps in four formats.

Every number comes from :mod:`planit.planning.costmap` and
:mod:`planit.evaluation.learned`, so the API says exactly what the library says.
Cost maps are immutable for (room, model version, resolution in whole mm) and are
kept in the app's :class:`~app.services.research.ResearchCache`, the grid and each
encoding once computed (concurrent requests for one map compute it once).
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
    MAX_CELLS,
    check_resolution,
    cost_grid,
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
#: Most cells of a cost map asked without an API key (the open reads): a 25 m x 25 m room
#: at 5 cm, a 5 m x 5 m one at 1 cm. Key holders may ask the library's MAX_CELLS (1e6):
#: they are known and rate-limited per key, and the map is computed in chunks, so its
#: memory is bounded whatever the size; only its CPU time (seconds) grows.
MAX_COSTMAP_CELLS = 250_000
#: Most cell x activity-instance pairs of a cost map asked without an API key. The work is
#: one set of log terms per pair: a stored room (a few instances) reaches the cell cap
#: first, but an inline room may hold 150 instances (100 activities, 50 people's presence),
#: which at 250,000 cells took 2.9 s of CPU per request (measured 2026-12-24), and each
#: edit of the room misses the cache. 5e6 pairs is about 0.4 s.
MAX_COSTMAP_PAIRS = 5_000_000
#: Most waypoint x activity-instance pairs ``POST /api/v1/cost`` scores without an API key:
#: its ``responsibilities`` hold one number per pair, so 10,000 waypoints in a room of 150
#: instances answered 21 MB to a 0.4 MB request. 250,000 is about 3.5 MB of JSON.
MAX_SCORED_PAIRS = 250_000
#: Resolutions are quantised to whole millimetres (3 decimals of a metre), for the cache
#: key *and* the computation: a request for 0.0100001 m is the 0.01 m map (and says so
#: in its `resolution`), so float noise neither misses the cache nor evicts others' maps.
RESOLUTION_DECIMALS = 3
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
    *,
    keyed: bool = False,
) -> CostOut:
    """Each waypoint's cost and responsibilities, and the trajectory's cost every way.

    Without an API key (``keyed`` False) at most :data:`MAX_SCORED_PAIRS` waypoint-instance
    pairs, else Invalid (422, ``field="waypoints"``)."""
    instances = room_instances(spec, params)
    pairs = len(waypoints) * len(instances)
    if not keyed and pairs > MAX_SCORED_PAIRS:
        raise Invalid(
            f"{len(waypoints)} waypoints in a room of {len(instances)} activity instances are "
            f"{pairs} waypoint-instance pairs, more than the {MAX_SCORED_PAIRS} a request "
            f"without an API key may score: send at most {MAX_SCORED_PAIRS // len(instances)} "
            "waypoints a request (or use an API key)",
            field="waypoints",
        )
    points = np.array([w[:2] for w in waypoints], dtype=float)
    at = waypoint_costs(points, spec, params)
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
    *,
    chunk_cells: int | None = None,
) -> CostMap:
    """The grid of :func:`planit.planning.costmap.cost_grid`, with each cell's responsible.

    The floor's cells are computed ``chunk_cells`` at a time (default
    :func:`planit.planning.costmap.cells_per_chunk`), so the model's (cells x instances)
    arrays stay a few tens of MB whatever the room; the result does not depend on it.
    """
    try:
        check_resolution(spec, resolution)
    except ValueError as exc:
        raise Invalid(str(exc), field="resolution") from exc
    grid = cost_grid(spec, params, resolution, chunk_cells=chunk_cells)
    # "Negligible" is relative to the whole map's largest cost.
    biggest = float(grid.cost.max()) if grid.cost.size else 0.0
    blamed = grid.cost >= NEGLIGIBLE_SHARE_OF_MAX * biggest if biggest > 0 else grid.cost > 0
    responsible = np.where(blamed, grid.dominant, -1)
    return CostMap(
        environment_id,
        version_id,
        grid.origin,
        resolution,
        grid.cost,
        grid.inside,
        responsible,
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


def quantised_resolution(resolution: float) -> float:
    """``resolution`` (metres) rounded to whole millimetres: the grid computed and cached."""
    if not math.isfinite(resolution):
        raise Invalid("resolution must be a finite number", field="resolution")
    return round(resolution, RESOLUTION_DECIMALS)


@dataclass(frozen=True)
class CostMapJob:
    """One cost-map request, checked: everything needed to compute it without a database."""

    room_key: str
    spec: EnvironmentSpec
    environment_id: str
    version_id: int
    params: AffordanceParams
    resolution: float  # whole millimetres (quantised_resolution)
    fmt: CostMapFormat

    def key(self, what: str) -> tuple[str, int, float, str]:
        """The cache key of this map's ``what``: ``"grid"`` or a format's value."""
        return (self.room_key, self.version_id, self.resolution, what)


def costmap_job(
    room_key: str,
    spec: EnvironmentSpec,
    environment_id: str,
    version_id: int,
    params: AffordanceParams,
    resolution: float,
    fmt: CostMapFormat,
    *,
    keyed: bool = False,
) -> CostMapJob:
    """The request at whole millimetres, or Invalid (422, ``field="resolution"``) when the
    resolution is out of range or makes more cells than the library's MAX_CELLS, or,
    without an API key (``keyed`` False), more than :data:`MAX_COSTMAP_CELLS` cells or
    :data:`MAX_COSTMAP_PAIRS` cell-instance pairs."""
    resolution = quantised_resolution(resolution)
    try:
        check_resolution(spec, resolution)
    except ValueError as exc:
        raise Invalid(str(exc), field="resolution") from exc
    h, w = grid_shape(spec, resolution)
    if not keyed and h * w > MAX_COSTMAP_CELLS:
        raise Invalid(
            f"a {resolution} m grid over this room has {h * w} cells, more than the "
            f"{MAX_COSTMAP_CELLS} a request without an API key may ask: use a coarser "
            f"resolution (or an API key, for up to {MAX_CELLS} cells)",
            field="resolution",
        )
    n_instances = len(room_instances(spec, params))
    if not keyed and h * w * n_instances > MAX_COSTMAP_PAIRS:
        raise Invalid(
            f"a {resolution} m grid over this room has {h * w} cells and the room "
            f"{n_instances} activity instances: {h * w * n_instances} cell-instance pairs, "
            f"more than the {MAX_COSTMAP_PAIRS} a request without an API key may ask: use a "
            "coarser resolution (or an API key)",
            field="resolution",
        )
    return CostMapJob(room_key, spec, environment_id, version_id, params, resolution, fmt)


def cached_costmap_bytes(cache: ResearchCache, job: CostMapJob) -> bytes | None:
    """The encoded map if the cache has it (cheap: no computing)."""
    encoded = cache.costmaps.get(job.key(job.fmt.value))
    return encoded if isinstance(encoded, bytes) else None


def costmap_bytes(
    cache: ResearchCache, job: CostMapJob, *, chunk_cells: int | None = None
) -> bytes:
    """The encoded cost map, from the cache when it was made before (CPU work: call it in a
    worker thread). Concurrent calls for one map compute it once: the others wait for it."""
    with cache.computing.hold(job.key("")):
        encoded = cached_costmap_bytes(cache, job)
        if encoded is not None:
            return encoded
        cm = cache.costmaps.get(job.key("grid"))
        if not isinstance(cm, CostMap):
            cm = compute_costmap(
                job.spec,
                job.environment_id,
                job.version_id,
                job.params,
                job.resolution,
                chunk_cells=chunk_cells,
            )
            cache.costmaps.put(job.key("grid"), cm)
        encoded = ENCODERS[job.fmt](cm)
        cache.costmaps.put(job.key(job.fmt.value), encoded)
        return encoded
