"""``POST /api/v1/plan``: a PR2 base path planned on the learned cost (docs/api.md, "Planning").

A plan is CPU work (``rrtstar``: ``time_limit_s`` in all; ``grid`` and ``shortest``:
at most ``planit.planning.preference.GRID_TIME_LIMIT_S``), so the route does not hold the
request's database session while it runs: it looks the room and the model up in
a short transaction (taking one of ``app.state.db_slots``, as every database
request does), then plans in a worker thread under ``PlanSlotsDep``, a
per-process limit on plans at once (more wait their turn).
"""

from __future__ import annotations

from functools import partial
from typing import Annotated

import anyio
from fastapi import APIRouter, Depends, Request

from app.api.auth import AUTH_RESPONSES, ExplorerGrant, PlanAccess
from app.api.costs import CacheDep
from app.api.deps import cpu_slots
from app.db import SessionFactory, transaction
from app.schemas.errors import ErrorOut
from app.schemas.plans import PlanIn, PlanOut
from app.schemas.research import DEFAULT_RESOLUTION_M, ERROR_RESPONSES
from app.services.errors import Forbidden, Invalid, NotFound
from app.services.learning import current_version
from app.services.research import ResearchCache, resolve_version, stored_spec, version_params
from planit.affordance.params import AffordanceParams
from planit.planning.preference import EndpointNotFree, NoPathFound, PlanResult, plan
from planit.world.spec import EnvironmentSpec

router = APIRouter(prefix="/api/v1", tags=["planning"], responses=AUTH_RESPONSES)

#: Plans computed at once per process (app.api.deps.CPU_SLOTS).
PlanSlotsDep = Annotated[anyio.CapacityLimiter, Depends(cpu_slots("plan_slots"))]

#: What a visitor of ``/explore`` may plan without a key: what the page asks for.
EXPLORER_PLANNERS = ("grid", "shortest")


def check_explorer_request(body: PlanIn) -> None:
    """Refuse (403) what the page never asks for: the grant is not a free API key."""
    if (
        body.environment is not None
        or body.planner not in EXPLORER_PLANNERS
        or body.resolution != DEFAULT_RESOLUTION_M
    ):
        raise Forbidden(
            "the /explore page's grant plans stored rooms (environment_id) with the grid "
            f"and shortest planners at {DEFAULT_RESOLUTION_M} m; for anything else use an "
            "API key (`planit keys create NAME`)"
        )


def _room_and_model(
    factory: SessionFactory, cache: ResearchCache, body: PlanIn
) -> tuple[EnvironmentSpec, int | None, AffordanceParams | None]:
    """The room, and the model (none for ``shortest`` before any model is learned)."""
    with transaction(factory) as session:
        if body.environment is not None:
            spec = body.environment
        else:
            assert body.environment_id is not None  # EnvironmentRef: exactly one
            spec = stored_spec(session, cache, body.environment_id)
        if body.model_version is None and body.planner == "shortest":
            version = current_version(session)
            if version is None:
                return spec, None, None
        else:
            try:
                version = resolve_version(session, body.model_version)
            except NotFound as exc:
                if body.model_version is not None:
                    raise  # the version asked for: the hint below would not help
                raise NotFound(f"{exc}; the 'shortest' planner needs no model") from None
        return spec, version.id, version_params(cache, version)


def _plan(body: PlanIn, spec: EnvironmentSpec, params: AffordanceParams | None) -> PlanResult:
    try:
        return plan(
            spec,
            params,
            body.start,
            body.goal,
            planner=body.planner,
            weight=body.weight,
            time_limit_s=body.time_limit_s,
            seed=body.seed,
            resolution=body.resolution,
        )
    except EndpointNotFree as exc:
        raise Invalid(str(exc), field=exc.which) from exc
    except NoPathFound as exc:
        raise Invalid(str(exc)) from exc
    except ValueError as exc:
        raise Invalid(str(exc)) from exc


@router.post(
    "/plan",
    responses={
        **ERROR_RESPONSES,
        403: {"model": ErrorOut, "description": "More than the /explore grant allows."},
    },
    summary="Plan a PR2 base path with the learned cost",
)
async def post_plan(
    caller: PlanAccess, body: PlanIn, request: Request, cache: CacheDep, planners: PlanSlotsDep
) -> PlanOut:
    """A collision-free path from `start` to `goal` minimising J = ∫ (1 + weight · c) ds, with
    c the learned planning cost per metre. `grid` is the optimum on the cost grid (scikit-image
    `MCP_Geometric` on the free space eroded by the PR2 footprint), `rrtstar` is OMPL's RRT*
    for `time_limit_s`, `shortest` ignores preferences. Every planner's path is scored by the
    same evaluator, so their `cost`s compare. A start or goal where the PR2 does not fit is a
    422 whose `field` says which. Needs an API key; the /explore page's visitors plan
    under its grant, in stored rooms with `grid` and `shortest` at the default resolution."""
    if isinstance(caller, ExplorerGrant):
        check_explorer_request(body)
    factory: SessionFactory = request.app.state.session_factory
    db_slots: anyio.CapacityLimiter = request.app.state.db_slots
    async with db_slots:
        spec, version_id, params = await anyio.to_thread.run_sync(
            partial(_room_and_model, factory, cache, body)
        )
    async with planners:
        result = await anyio.to_thread.run_sync(partial(_plan, body, spec, params))
    return PlanOut(
        environment_id=spec.id if body.environment is not None else str(body.environment_id),
        model_version=version_id,
        planner=result.planner,
        path=result.path.tolist(),
        length_m=result.length_m,
        cost=result.cost,
        preference_cost=result.preference_cost,
        weight=body.weight,
        stats=result.stats,
    )
