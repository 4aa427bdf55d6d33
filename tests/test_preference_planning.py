"""Planning with the learned cost (planit.planning.preference): the paper's claim and the edges.

The claim (issue 12, "Done when"): in a living room where the straight line
from start to goal passes between a person and the TV they watch, the plans of
``grid`` and ``rrtstar`` under a model *learned* from a simulated crowd's
labels keep out of that line of sight, and ``shortest`` does not. In the
hand-made watching room the planner under the crowd's *true* preference
crosses the line itself, 0.66 m before the TV, where the watcher minds least
(docs/planning.md); there the claim is held as the crowd would judge it: the
learned plans cost what the true preference's plan costs, and far less than
``shortest``.
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path

import numpy as np
import pytest

from planit.affordance.params import REFERENCE_PARAMS, AffordanceParams
from planit.dataset import EnvironmentRecord, generate_rooms
from planit.planning import preference
from planit.planning.collision import CollisionWorld
from planit.planning.objective import CostField, path_cost, pull_string
from planit.planning.preference import (
    MAX_PLAN_CELLS,
    MAX_TIME_LIMIT_S,
    EndpointNotFree,
    NoPathFound,
    PlannerName,
    PlanningTimeout,
    PlanResult,
    check_plan_cells,
    plan,
)
from planit.planning.sampler import endpoint_candidates
from planit.world import geometry
from planit.world.spec import EnvironmentSpec
from tests.planning_fixtures import (
    GOAL,
    START,
    WATCHING_ROOM,
    WEIGHT,
    crosses_line_of_sight,
    learned,
    true_cost,
    watching_room,
)

#: RRT*'s iteration budget in the planning tests. A wall-clock stop left it 720-800
#: iterations in the watching room on a quiet machine, and a J on either side of the first
#: test's bar; 2,000 is where it has converged there (4,000 gives the same J), in about
#: 0.4 s. In the generated living room seeds 3-5 keep out of the sight line at 1,000, 2,000
#: and 4,000 iterations alike.
RRT_ITERATIONS = 2000


@pytest.fixture(scope="module")
def model() -> AffordanceParams:
    return learned()


def plan_each(
    spec: EnvironmentSpec,
    model: AffordanceParams,
    start: tuple[float, float],
    goal: tuple[float, float],
) -> dict[str, PlanResult]:
    """Plans by each planner under ``model``, RRT* by its iteration budget, so each plan
    depends on the seed alone."""
    return {
        name: plan(
            spec,
            model,
            start,
            goal,
            planner=name,
            weight=WEIGHT,
            time_limit_s=MAX_TIME_LIMIT_S,
            seed=3,
            max_iterations=RRT_ITERATIONS if name == "rrtstar" else None,
        )
        for name in ("shortest", "grid", "rrtstar")
    }


def assert_collision_free(result: PlanResult, spec: EnvironmentSpec) -> None:
    world = CollisionWorld.from_spec(spec)
    assert result.path.shape[1] == 3
    assert not world.footprint_collisions(result.path).any()
    steps = np.linalg.norm(np.diff(result.path[:, :2], axis=0), axis=1)
    assert steps.max() <= 0.05 + 1e-9  # every waypoint's footprint was checked


@pytest.mark.slow
def test_learned_plans_cost_the_watcher_what_the_true_preferences_plan_does(
    model: AffordanceParams,
) -> None:
    spec = watching_room()
    straight = np.array([START, GOAL])
    assert crosses_line_of_sight(straight, spec)
    results = plan_each(spec, model, START, GOAL)
    best = plan(spec, REFERENCE_PARAMS, START, GOAL, planner="grid", weight=WEIGHT, seed=3)
    assert crosses_line_of_sight(results["shortest"].path, spec)
    judged = true_cost(results["shortest"].path, spec)
    grid = true_cost(results["grid"].path, spec)
    assert grid <= 0.5 * judged, (grid, judged)
    assert grid <= 1.05 * true_cost(best.path, spec)
    assert true_cost(results["rrtstar"].path, spec) <= 0.75 * judged
    for result in results.values():
        assert_collision_free(result, spec)
        assert np.allclose(result.path[0, :2], START)
        assert np.allclose(result.path[-1, :2], GOAL)
    # The detour is longer but, under the learned cost, cheaper.
    shortest = results["shortest"]
    for name in ("grid", "rrtstar"):
        assert results[name].length_m > shortest.length_m
        assert results[name].cost < 0.9 * shortest.cost
        assert results[name].preference_cost < shortest.preference_cost


def _free_standing_watch(spec: EnvironmentSpec) -> tuple[np.ndarray, np.ndarray] | None:
    """(watcher xy, TV xy) of a watcher on a seat 0.9 m or more from every wall, if any."""
    width, depth = spec.room.outline[2]
    for activity in spec.activities:
        human = spec.humans_by_id[activity.human]
        if activity.type.value != "watching" or human.seat is None:
            continue
        corners = spec.objects_by_id[human.seat].corners()
        x, y = corners[:, 0], corners[:, 1]
        if min(x.min(), y.min(), width - x.max(), depth - y.max()) >= 0.9:
            return human.pose.xy, spec.target_position(activity)
    return None


def _pair_across(
    spec: EnvironmentSpec, watcher: np.ndarray, tv: np.ndarray
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The first pair of endpoint candidates whose straight line crosses the line of sight
    in its watcher's half, each end 1 m or more from that line (so the crossing is no graze)."""
    ends = endpoint_candidates(spec, CollisionWorld.from_spec(spec))
    along = (tv - watcher) / np.linalg.norm(tv - watcher)
    normal = np.array([-along[1], along[0]])
    for i, a in enumerate(ends):
        for b in ends[i + 1 :]:
            if not geometry.segments_cross(a[None], b[None], watcher[None], tv[None]).any():
                continue
            if min(abs((a - watcher) @ normal), abs((b - watcher) @ normal)) < 1.0:
                continue

            # Where the line a-b meets the line of sight, as a fraction from the watcher.
            def cross(u: np.ndarray, v: np.ndarray) -> float:
                return float(u[0] * v[1] - u[1] * v[0])

            fraction = cross(a - watcher, b - a) / cross(tv - watcher, b - a)
            if fraction <= 0.5:
                return (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))
    return None


@pytest.mark.slow
def test_learned_plans_keep_out_of_the_line_of_sight_in_a_generated_room(
    model: AffordanceParams,
) -> None:
    """The same claim in a generated living room with a free-standing seat (seed 0)."""
    chosen = None
    for record in generate_rooms(0, 4, seed=0, free_standing_seat=1.0):
        watch = _free_standing_watch(record.spec)
        pair = _pair_across(record.spec, *watch) if watch else None
        if pair:
            chosen = record.spec, pair
            break
    assert chosen is not None
    spec, (start, goal) = chosen
    assert spec.id == "living-room-s0-001"  # the room docs/planning.md names
    assert crosses_line_of_sight(np.array([start, goal]), spec)
    results = plan_each(spec, model, start, goal)
    assert crosses_line_of_sight(results["shortest"].path, spec)
    assert not crosses_line_of_sight(results["grid"].path, spec)
    assert not crosses_line_of_sight(results["rrtstar"].path, spec)
    for result in results.values():
        assert_collision_free(result, spec)
        assert np.allclose(result.path[0, :2], start)
        assert np.allclose(result.path[-1, :2], goal)


@pytest.mark.slow
def test_grid_is_never_costlier_than_shortest_in_generated_rooms(model: AffordanceParams) -> None:
    spec = generate_rooms(0, 3, seed=1)[1].spec  # not one the model learned from
    ends = endpoint_candidates(spec, CollisionWorld.from_spec(spec))
    compared = 0
    for a, b in zip(ends[:3], ends[::-1][:3], strict=True):
        grid = plan(spec, model, a, b, planner="grid", weight=2.0)
        shortest = plan(spec, model, a, b, planner="shortest", weight=2.0)
        assert grid.cost <= shortest.cost
        assert grid.length_m >= shortest.length_m - 0.05
        assert_collision_free(grid, spec)
        compared += 1
    assert compared == 3


def test_weight_zero_makes_grid_the_shortest_path() -> None:
    spec = watching_room()
    grid = plan(spec, REFERENCE_PARAMS, START, GOAL, planner="grid", weight=0.0)
    shortest = plan(spec, REFERENCE_PARAMS, START, GOAL, planner="shortest", weight=0.0)
    assert grid.length_m == pytest.approx(shortest.length_m, abs=0.02)
    straight = math.dist(START, GOAL)
    assert shortest.length_m == pytest.approx(straight, abs=0.02)
    assert shortest.cost == pytest.approx(shortest.length_m)


def test_shortest_needs_no_model_and_is_scored_with_one() -> None:
    spec = watching_room()
    bare = plan(spec, None, START, GOAL, planner="shortest")
    assert bare.preference_cost == 0.0
    assert bare.cost == pytest.approx(bare.length_m)
    scored = plan(spec, REFERENCE_PARAMS, START, GOAL, planner="shortest", weight=2.0)
    assert np.array_equal(scored.path, bare.path)  # planned alike: preferences ignored
    assert scored.preference_cost > 0
    assert scored.cost == pytest.approx(scored.length_m + 2.0 * scored.preference_cost)


def test_plans_are_deterministic_for_a_seed() -> None:
    spec = watching_room()
    one = plan(spec, REFERENCE_PARAMS, START, GOAL, planner="grid", weight=WEIGHT)
    two = plan(spec, REFERENCE_PARAMS, START, GOAL, planner="grid", weight=WEIGHT)
    assert np.array_equal(one.path, two.path)

    def rrt(seed: int) -> PlanResult:
        return plan(
            spec,
            REFERENCE_PARAMS,
            START,
            GOAL,
            planner="rrtstar",
            weight=WEIGHT,
            seed=seed,
            time_limit_s=MAX_TIME_LIMIT_S,
            max_iterations=300,
        )

    first, again, other = rrt(7), rrt(7), rrt(8)
    assert first.stats["iterations"] == 300
    assert np.array_equal(first.path, again.path)
    assert first.stats["tree_cost"] == again.stats["tree_cost"]
    # Another seed grows another tree (its simplified path may still be the same line).
    assert first.stats["tree_cost"] != other.stats["tree_cost"]


@pytest.mark.parametrize(
    ("start", "goal", "which"),
    [
        ((3.6, 2.5), GOAL, "start"),  # on the watcher's chair
        (START, (0.3, 2.5), "goal"),  # on the TV stand
        (START, (8.0, 1.0), "goal"),  # outside the room
        ((0.1, 0.1), GOAL, "start"),  # in a corner: the footprint hits the walls
    ],
)
def test_an_endpoint_off_the_free_floor_is_named(
    start: tuple[float, float], goal: tuple[float, float], which: str
) -> None:
    with pytest.raises(EndpointNotFree) as caught:
        plan(watching_room(), REFERENCE_PARAMS, start, goal, planner="grid")
    assert isinstance(caught.value, ValueError)
    assert caught.value.which == which
    point = start if which == "start" else goal
    message = str(caught.value)
    assert message.startswith(which)
    assert f"({point[0]:.3f}, {point[1]:.3f})" in message


def test_no_path_between_parts_of_a_room_is_its_own_error() -> None:
    walled = copy.deepcopy(WATCHING_ROOM)
    for i, y in enumerate((0.8, 2.5, 4.2)):  # gaps of 30 cm: the PR2 cannot pass
        walled["objects"].append(
            {
                "id": f"wardrobe-{i}",
                "type": "wardrobe",
                "pose": {"x": 5.0, "y": y, "theta": 0.0},
                "width": 1.4,
                "depth": 0.6,
                "height": 2.0,
            }
        )
    spec = EnvironmentSpec.model_validate(walled)
    for planner in ("grid", "shortest"):
        with pytest.raises(NoPathFound):
            plan(spec, REFERENCE_PARAMS, (2.0, 1.0), (6.2, 2.5), planner=planner)
    with pytest.raises(NoPathFound):
        plan(spec, REFERENCE_PARAMS, (2.0, 1.0), (6.2, 2.5), planner="rrtstar", time_limit_s=0.2)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"weight": -1.0}, "weight"),
        ({"weight": math.nan}, "weight"),
        ({"weight": math.inf}, "weight"),
        ({"time_limit_s": 0.0}, "time_limit_s"),
        ({"time_limit_s": 31.0}, "time_limit_s"),
        ({"time_limit_s": math.nan}, "time_limit_s"),
        ({"planner": "dijkstra"}, "planner"),
        ({"resolution": 0.001}, "resolution"),
        ({"resolution": 0.01}, "coarser resolution"),
        ({"max_iterations": 0}, "max_iterations"),
        ({"params": None}, "needs a model"),
    ],
)
def test_bad_inputs_are_value_errors(kwargs: dict[str, object], fragment: str) -> None:
    arguments: dict[str, object] = {"params": REFERENCE_PARAMS, "planner": "grid", **kwargs}
    with pytest.raises(ValueError, match=fragment) as caught:
        plan(watching_room(), start=START, goal=GOAL, **arguments)  # type: ignore[arg-type]
    assert not isinstance(caught.value, EndpointNotFree | NoPathFound)


def test_the_evaluator_integrates_the_cost_and_pulling_never_raises_it() -> None:
    flat = CostField(np.zeros(2), 0.05, np.full((20, 40), 0.5))
    segment = np.array([[0.2, 0.2], [1.7, 0.6]])
    j, preference, length = path_cost(segment, flat, 3.0)
    assert length == pytest.approx(math.dist(*segment))
    assert preference == pytest.approx(0.5 * length)
    assert j == pytest.approx(length * (1 + 3.0 * 0.5))

    rng = np.random.default_rng(1)
    bumpy = CostField(np.zeros(2), 0.05, rng.uniform(0, 4, (40, 40)))
    zigzag = np.column_stack([np.linspace(0.2, 1.8, 15), 1.0 + 0.3 * rng.standard_normal(15)])
    before = path_cost(zigzag, bumpy, 2.0)[0]
    pulled = pull_string(zigzag, lambda a, b: True, bumpy, 2.0)
    assert len(pulled) < len(zigzag)
    assert np.array_equal(pulled[[0, -1]], zigzag[[0, -1]])
    assert path_cost(pulled, bumpy, 2.0)[0] <= before


def test_the_readme_example_room_is_the_tested_one() -> None:
    """docs/examples/watching-room (imported for the README's video) is this test's room."""
    path = Path(__file__).parents[1] / "docs" / "examples" / "watching-room" / "environments.jsonl"
    (line,) = path.read_text().splitlines()
    record = EnvironmentRecord.model_validate_json(line)
    assert record.spec == watching_room()


#: At 20 cm the free space's cells are so coarse that the planners' first three margins
#: give paths that fail the exact footprint check: rrtstar used to run four full solves
#: here (4 x 0.5 s of solving, 2.1 s measured, ``stats["attempts"] == 4`` for seeds 0-2).
COARSE_RESOLUTION_M = 0.2


def plan_in_time(planner: PlannerName, **kwargs: float) -> tuple[PlanResult | None, str, float]:
    """(the plan or None, the PlanningTimeout's message or "", seconds taken)."""
    began = time.perf_counter()
    try:
        result = plan(
            watching_room(),
            REFERENCE_PARAMS,
            START,
            GOAL,
            planner=planner,
            weight=WEIGHT,
            resolution=COARSE_RESOLUTION_M,
            **kwargs,  # type: ignore[arg-type]
        )
    except PlanningTimeout as exc:
        return None, str(exc), time.perf_counter() - began
    return result, "", time.perf_counter() - began


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rrtstar_retries_share_one_time_limit(seed: int) -> None:
    limit = 0.5
    result, timeout, seconds = plan_in_time("rrtstar", time_limit_s=limit, seed=seed)
    # Generous for a loaded 2-core machine, and still below the 4 x 0.5 s the retries took.
    assert seconds <= 2 * limit + 0.5
    if result is None:
        assert "ran out" in timeout
        assert "0.5 s (time_limit_s)" in timeout
    else:
        assert_collision_free(result, watching_room())
        assert result.stats["budget_s"] == limit
        assert float(result.stats["total_s"]) <= seconds


def test_grid_gives_up_at_its_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    unbounded, _, _ = plan_in_time("grid")
    assert unbounded is not None
    assert unbounded.stats["attempts"] == 4  # four margins, with searches and free spaces
    assert unbounded.stats["out_of_time"] == 0
    monkeypatch.setattr(preference, "GRID_TIME_LIMIT_S", 0.02)
    result, timeout, seconds = plan_in_time("grid")
    assert seconds <= float(unbounded.stats["total_s"]) / 2 + 0.3
    if result is None:
        assert "GRID_TIME_LIMIT_S" in timeout
        assert "ran out" in timeout
    else:  # stopped between margins with a path that had already passed
        assert result.stats["out_of_time"] == 1
        assert int(result.stats["attempts"]) < 4
        assert_collision_free(result, watching_room())


def test_a_planning_grid_over_the_cap_is_refused_before_any_work() -> None:
    spec = watching_room()  # 7 m x 5 m: 350,000 cells at 1 cm
    with pytest.raises(ValueError, match="coarser resolution") as caught:
        plan(spec, REFERENCE_PARAMS, START, GOAL, planner="grid", resolution=0.01)
    assert not isinstance(caught.value, NoPathFound)
    message = str(caught.value)
    assert "350000 cells" in message
    assert f"more than {MAX_PLAN_CELLS}" in message
    assert "at least 0.012 m" in message
    check_plan_cells(spec, 0.012)  # the suggested resolution passes
    with pytest.raises(ValueError, match="coarser"):
        check_plan_cells(spec, 0.011)
    assert issubclass(PlanningTimeout, NoPathFound)  # the API maps both to 422
