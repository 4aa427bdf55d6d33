"""A stored scene's heat cloud as numbers, for the viewer at ``/models/heatcloud``
(``GET /api/v1/manipulation/scenes/{id}/heatcloud``, docs/manipulation.md).

:func:`heat_cloud` is :func:`planit.manipulation.heatcloud.cost_grid` for a stored
scene under a version's manipulation model, bounded to :data:`MAX_HEAT_CLOUD_CELLS`.
"""

from __future__ import annotations

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Environment, EnvironmentCategory, ModelVersion
from app.schemas.manipulation import HEAT_CLOUD_AXES, MAX_HEAT_CLOUD_CELLS, HeatCloudOut
from app.services.errors import Invalid, NotFound
from app.services.manipulation_learning import KEY, version_pair_params
from app.services.research import resolve_version
from planit.manipulation.heatcloud import cost_grid
from planit.manipulation.params import PairParams
from planit.manipulation.spec import ManipulationScene

#: Significant digits of a heat cloud's values in JSON (the page colours 256 levels).
VALUE_DIGITS = 4


def stored_scene(session: Session, scene_id: str) -> ManipulationScene:
    """The stored manipulation scene ``scene_id``; NotFound for none and for a navigation room."""
    env = session.get(Environment, scene_id)
    if env is None:
        raise NotFound(f"manipulation scene {scene_id!r} does not exist")
    if env.category is not EnvironmentCategory.manipulation:
        raise NotFound(f"environment {scene_id!r} is a navigation room, not a manipulation scene")
    return ManipulationScene.model_validate(env.spec)


def manipulation_params(version: ModelVersion) -> PairParams:
    """The version's manipulation model; NotFound when it has none, Invalid when unreadable."""
    try:
        params = version_pair_params(version.parameters)
    except ValueError as exc:
        raise Invalid(f"model version {version.id} cannot be read by this server: {exc}") from exc
    if params is None:
        raise NotFound(
            f"model version {version.id} has no manipulation model: label manipulation videos "
            "(or `planit manipulation simulate`) and learn again"
        )
    return params


def grid_shape(scene: ManipulationScene, cell_m: float) -> tuple[int, int, int]:
    """Cells along x, y, z of the scene's workspace at ``cell_m`` (as ``cost_grid`` makes them)."""
    lo, hi = scene.workspace
    n = [len(np.arange(a + cell_m / 2, b, cell_m)) for a, b in zip(lo, hi, strict=True)]
    return n[0], n[1], n[2]


def heat_cloud(
    session: Session, scene_id: str, version_id: int | None, axis: str, cell_m: float
) -> HeatCloudOut:
    """The scene's c(t | E) on its workspace grid with the held axis ``axis`` (a name of
    :data:`HEAT_CLOUD_AXES`), under the version's manipulation model (default: current).
    Invalid (``cell_m``) when the grid would have more than :data:`MAX_HEAT_CLOUD_CELLS`."""
    scene = stored_scene(session, scene_id)
    version = resolve_version(session, version_id)
    params = manipulation_params(version)
    shape = grid_shape(scene, cell_m)
    cells = shape[0] * shape[1] * shape[2]
    if cells > MAX_HEAT_CLOUD_CELLS:
        raise Invalid(
            f"a {cell_m:g} m grid over this workspace has {cells} cells, at most "
            f"{MAX_HEAT_CLOUD_CELLS} are served: use a larger cell_m",
            field="cell_m",
        )
    vector = HEAT_CLOUD_AXES[axis]
    grid = cost_grid(scene, params, vector, cell_m=cell_m)
    values = grid.values.ravel()
    reachable = grid.reachable.ravel()
    return HeatCloudOut(
        model_version=version.id,
        scene_id=scene.id,
        axis=vector,
        cell_m=cell_m,
        shape=shape,
        ticks=(
            [round(float(t), 4) for t in grid.ticks[0]],
            [round(float(t), 4) for t in grid.ticks[1]],
            [round(float(t), 4) for t in grid.ticks[2]],
        ),
        values=[float(f"{v:.{VALUE_DIGITS}g}") for v in values.tolist()],
        reachable=reachable.tolist(),
        max=float(values[reachable].max()) if reachable.any() else 0.0,
        heads=[(float(h[0]), float(h[1]), float(h[2])) for h in (p.head for p in scene.people)],
        scene=scene,
    )


#: Model versions the viewer offers at most (the newest with a manipulation model).
MAX_VIEWER_VERSIONS = 50
#: Scenes the viewer's picker lists at most.
MAX_VIEWER_SCENES = 500


def viewer_choices(session: Session) -> tuple[list[str], list[tuple[int, bool]]]:
    """The manipulation scenes' ids (at most :data:`MAX_VIEWER_SCENES`, by id) and the
    (id, is current) of the newest versions that have a manipulation model."""
    scenes = list(
        session.scalars(
            select(Environment.id)
            .where(Environment.category == EnvironmentCategory.manipulation)
            .order_by(Environment.id)
            .limit(MAX_VIEWER_SCENES)
        )
    )
    versions = [
        (v.id, v.is_current)
        for v in session.scalars(
            select(ModelVersion).order_by(ModelVersion.id.desc()).limit(MAX_VIEWER_VERSIONS)
        )
        if isinstance(v.parameters, dict) and KEY in v.parameters
    ]
    return scenes, versions
