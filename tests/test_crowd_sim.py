"""The simulated crowd: each proxemic rule, the preference registry, annotators, the CLI."""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import pairwise
from typing import Any

import numpy as np
import pytest
from sqlalchemy import func, select

from app.db import SessionFactory
from app.models import Annotator, LabelSubmission
from app.settings import Settings
from planit import proxemics
from planit.affordance.features import instances_of
from planit.affordance.model import cost_map
from planit.affordance.params import REFERENCE_PARAMS
from planit.crowd_sim import (
    NO_QUIRKS,
    Crowd,
    SimulatedAnnotator,
    judge,
    levels,
    make_crowd,
    noise_free_scores,
    personal_thresholds,
    thresholds,
)
from planit.evaluation.options import relabel
from planit.evaluation.protocol import Labelled, Room
from planit.evaluation.scores import aggregate_scores, annotator_score
from planit.preference_map import preference_map, side_by_side
from planit.preferences import PREFERENCE_NAMES, UnknownPreference, get_preference
from planit.render.video import frame_count
from planit.segments import LABELS, Segment, validate_segments
from planit.world.spec import EnvironmentSpec
from tests.crowd_fixtures import seed_sampled_rooms
from tests.helpers import run_planit
from tests.world_fixtures import base_spec

# ---- rooms with one thing in them ---------------------------------------------------

STAND: dict[str, Any] = {"type": "tv_stand", "width": 1.4, "depth": 0.45, "height": 0.5}
TV: dict[str, Any] = {"type": "tv", "width": 1.1, "depth": 0.12, "height": 0.65}


def _room(
    humans: Sequence[dict[str, Any]],
    objects: Sequence[dict[str, Any]] = (),
    activities: Sequence[tuple[str, str, str]] = (),
) -> EnvironmentSpec:
    """A 10 m x 10 m room; ``activities`` are (type, human, target)."""
    return EnvironmentSpec.model_validate(
        {
            "id": "rule-room",
            "category": "living_room",
            "room": {"outline": [[0, 0], [10, 0], [10, 10], [0, 10]]},
            "objects": list(objects),
            "humans": list(humans),
            "activities": [
                {"id": f"a{i}", "type": kind, "human": human, "target": target}
                for i, (kind, human, target) in enumerate(activities)
            ],
        }
    )


def _human(
    id_: str, x: float, y: float, theta: float, posture: str = "standing", **extra: Any
) -> dict[str, Any]:
    return {"id": id_, "pose": {"x": x, "y": y, "theta": theta}, "posture": posture, **extra}


def _object(id_: str, x: float, y: float, theta: float = 0.0, **kind: Any) -> dict[str, Any]:
    return {"id": id_, "pose": {"x": x, "y": y, "theta": theta}, **kind}


def _at(*points: tuple[float, float]) -> np.ndarray:
    return np.array(points, dtype=float)


LONE = _room([_human("p", 5.0, 5.0, 0.0)])
WATCHER = _room(
    [_human("w", 6.0, 5.0, math.pi)],
    [_object("stand", 0.25, 5.0, **STAND), _object("tv", 0.25, 5.0, on="stand", **TV)],
    [("watching", "w", "tv")],
)
TALKERS = _room(
    [_human("a", 3.0, 5.0, 0.0), _human("b", 7.0, 5.0, math.pi)],
    activities=[("interacting", "a", "b"), ("interacting", "b", "a")],
)
CHAIR: dict[str, Any] = {"type": "chair", "width": 0.5, "depth": 0.5, "height": 0.9}
DESK_AND_LAPTOP = [
    _object("chair", 5.0, 5.0, math.pi / 2, **CHAIR),
    _object("desk", 5.0, 6.1, -math.pi / 2, type="desk", width=1.2, depth=0.6, height=0.75),
    _object(
        "laptop", 5.0, 6.1, -math.pi / 2, type="laptop", width=0.35, depth=0.25, height=0.02,
        on="desk",
    ),
]  # fmt: skip
WORKER = _room(
    [_human("w", 5.0, 5.0, math.pi / 2, "sitting", seat="chair")],
    DESK_AND_LAPTOP,
    [("working", "w", "laptop")],
)
SEATED_IDLE = _room([_human("s", 5.0, 5.0, math.pi / 2, "sitting", seat="chair")], DESK_AND_LAPTOP)
WALKER = _room(
    [_human("w", 5.0, 5.0, 0.0, "walking")],
    [_object("door", 10.0, 5.0, math.pi, type="door", width=0.9, depth=0.05, height=2.05)],
    [("walking", "w", "door")],
)
REACHER = _room(
    [_human("r", 5.0, 5.0, math.pi / 2)],
    [_object("lamp", 5.0, 6.0, type="lamp", width=0.35, depth=0.35, height=1.6)],
    [("reaching", "r", "lamp")],
)


def _gap_point(spec: EnvironmentSpec, gap: float, angle: float) -> tuple[float, float]:
    """The point whose body gap to the room's first human is ``gap``, at ``angle`` from
    where that human faces."""
    h = spec.humans[0]
    r = gap + h.radius + proxemics.ROBOT_RADIUS_M
    direction = h.pose.theta + angle
    return (h.pose.x + r * math.cos(direction), h.pose.y + r * math.sin(direction))


# ---- rule 1: personal space -------------------------------------------------------


@pytest.mark.parametrize("theta", [0.0, math.pi / 2, -2.5])
@pytest.mark.parametrize("gap", [0.3, 0.45, 0.8])
def test_personal_space_is_larger_in_front_than_to_the_side_than_behind(
    theta: float, gap: float
) -> None:
    spec = _room([_human("p", 5.0, 5.0, theta)])
    front, side, back = proxemics.personal_space(
        _at(*(_gap_point(spec, gap, a) for a in (0.0, math.pi / 2, math.pi))), spec
    )
    assert front > side >= back
    assert front > back


def test_personal_space_ends_at_the_egg() -> None:
    ahead = proxemics.personal_space(
        _at(_gap_point(LONE, proxemics.PERSONAL_FRONT_M + 0.01, 0.0)), LONE
    )
    behind = proxemics.personal_space(
        _at(_gap_point(LONE, proxemics.PERSONAL_BACK_M + 0.01, math.pi)), LONE
    )
    assert ahead[0] == behind[0] == 0.0


@pytest.mark.parametrize("angle", [0.0, 1.0, math.pi])
def test_the_intimate_zone_is_a_near_step_in_every_direction(angle: float) -> None:
    ramp = proxemics.INTIMATE_RAMP_M
    inside, outside = proxemics.personal_space(
        _at(
            _gap_point(LONE, proxemics.INTIMATE_GAP_M - ramp, angle),
            _gap_point(LONE, proxemics.INTIMATE_GAP_M + ramp, angle),
        ),
        LONE,
    )
    egg_change = 2 * ramp / proxemics.PERSONAL_BACK_M  # the steepest the egg falls
    assert inside - outside >= proxemics.INTIMATE_COST - egg_change


# ---- rule 2: sight lines ---------------------------------------------------------


def test_the_watchers_strip_is_costly_along_the_middle_and_not_beside_it() -> None:
    xs = np.linspace(1.0, 5.5, 10)
    width = proxemics.SIGHT_HALF_WIDTH_M
    on = proxemics.sight_lines(np.stack([xs, np.full(10, 5.0)], axis=1), WATCHER)
    edge = proxemics.sight_lines(np.stack([xs, np.full(10, 5.0 + width - 0.02)], axis=1), WATCHER)
    beside = proxemics.sight_lines(np.stack([xs, np.full(10, 5.0 - width - 0.02)], axis=1), WATCHER)
    assert (on >= proxemics.SIGHT_FAR_COST).all()
    np.testing.assert_allclose(edge, on)  # constant width: as costly at the strip's edge
    assert (beside == 0.0).all()
    assert np.all(np.diff(on) > 0)  # the watcher is at x = 6: costlier nearer the eyes
    behind_the_watcher = proxemics.sight_lines(_at((7.0, 5.0)), WATCHER)
    assert behind_the_watcher[0] == 0.0


def test_a_conversation_costs_the_same_all_along_and_counts_once() -> None:
    width = proxemics.SIGHT_HALF_WIDTH_M
    on = proxemics.sight_lines(_at((3.5, 5.0), (5.0, 5.0), (6.5, 5.0)), TALKERS)
    beside = proxemics.sight_lines(_at((5.0, 5.0 + width + 0.02)), TALKERS)
    np.testing.assert_allclose(on, proxemics.TALK_COST)  # both activities, one strip
    assert beside[0] == 0.0


# ---- rule 3: path ahead -----------------------------------------------------------


def test_the_walkers_path_ahead_is_costly_sooner_and_free_behind() -> None:
    width = proxemics.WALK_HALF_WIDTH_M
    ahead = proxemics.path_ahead(_at((6.0, 5.0), (7.5, 5.0), (9.5, 5.0)), WALKER)
    assert ahead[0] > ahead[1] > ahead[2] >= proxemics.WALK_FAR_COST
    off = proxemics.path_ahead(_at((3.0, 5.0), (7.5, 5.0 + width + 0.02)), WALKER)
    assert (off == 0.0).all()


# ---- rule 4: over the shoulder ----------------------------------------------------


@pytest.mark.parametrize("gap", [0.1, 0.35, 0.6, 0.9])
def test_behind_a_worker_costs_more_than_in_front_at_the_same_distance(gap: float) -> None:
    front, behind = proxemics.proxemic_cost(
        _at(_gap_point(WORKER, gap, 0.0), _gap_point(WORKER, gap, math.pi)), WORKER
    )
    assert behind > front
    shoulder = proxemics.over_the_shoulder(_at(_gap_point(WORKER, gap, 0.0)), WORKER)
    assert shoulder[0] == 0.0


def test_only_a_working_person_minds_the_shoulder() -> None:
    behind = _at(_gap_point(SEATED_IDLE, 0.6, math.pi))
    assert proxemics.over_the_shoulder(behind, SEATED_IDLE)[0] == 0.0
    assert proxemics.over_the_shoulder(behind, WORKER)[0] > 0.0


# ---- rule 5: arm reach ------------------------------------------------------------


def test_the_reaching_arm_zone_lies_towards_the_object_only() -> None:
    towards, mirrored, far = proxemics.arm_reach(_at((5.5, 5.5), (5.5, 4.5), (6.5, 5.5)), REACHER)
    assert towards == proxemics.REACH_COST
    assert mirrored == far == 0.0


# ---- the preferences ---------------------------------------------------------------


def test_proxemic_cost_is_the_sum_of_its_rules_vectorised_and_nonnegative() -> None:
    spec = EnvironmentSpec.model_validate(base_spec())
    xs, ys = np.meshgrid(np.linspace(0.1, 5.9, 40), np.linspace(0.1, 4.9, 30))
    points = np.stack([xs.ravel(), ys.ravel()], axis=1)
    waypoints = np.column_stack([points, np.zeros(len(points)), np.arange(len(points)) / 10])
    cost = proxemics.proxemic_cost(waypoints, spec)
    assert cost.shape == (len(points),)
    assert (cost >= 0).all()
    assert (cost > 0).any()
    total = sum(rule(points, spec) for rule in proxemics.RULES.values())
    np.testing.assert_allclose(cost, total)
    some = range(0, len(points), 97)
    one_by_one = [proxemics.proxemic_cost(waypoints[i : i + 1], spec)[0] for i in some]
    np.testing.assert_allclose(one_by_one, cost[::97])


def test_the_planit_preference_is_the_reference_mixture() -> None:
    spec = EnvironmentSpec.model_validate(base_spec())
    waypoints = np.array([[1.0 + 0.2 * i, 2.5, 0.0, 0.4 * i] for i in range(20)])
    expected = cost_map(waypoints[:, :2], instances_of(spec), REFERENCE_PARAMS)
    np.testing.assert_allclose(get_preference("planit")(waypoints, spec), expected)


def test_an_unknown_preference_names_the_known_ones() -> None:
    assert PREFERENCE_NAMES == ("planit", "proxemic")
    with pytest.raises(UnknownPreference, match="'nope'; known: planit, proxemic"):
        get_preference("nope")


# ---- annotators -------------------------------------------------------------------

TIMES = np.arange(11) * 0.2  # one waypoint every 0.2 s; edges fall on 0.1, 0.3, …
BAD_MIDDLE = np.array([0, 0, 0, 9, 9, 9, 0, 0, 0, 0, 0], dtype=float)


def _waypoints(times: np.ndarray) -> np.ndarray:
    return np.column_stack([times, np.zeros_like(times), np.zeros_like(times), times])


def test_a_plain_annotator_marks_the_costly_stretch_bad() -> None:
    person = SimulatedAnnotator("plain", boundary_sd_s=0.0)
    segments = judge(
        _waypoints(TIMES), BAD_MIDDLE, person, bad_above=5.0, good_below=1.0,
        duration_s=2.0, fps=10.0, rng=np.random.default_rng(0),
    )  # fmt: skip
    assert segments == [
        Segment(0.0, 0.5, "good"),
        Segment(0.5, 1.1, "bad"),
        Segment(1.1, 2.0, "good"),
    ]


def test_a_late_annotator_marks_every_edge_late() -> None:
    person = SimulatedAnnotator("late", boundary_sd_s=0.0, delay_s=0.3)
    segments = judge(
        _waypoints(TIMES), BAD_MIDDLE, person, bad_above=5.0, good_below=1.0,
        duration_s=2.0, fps=10.0, rng=np.random.default_rng(0),
    )  # fmt: skip
    assert [(s.start_s, s.end_s) for s in segments] == [(0.0, 0.8), (0.8, 1.4), (1.4, 2.0)]


def test_judged_segments_are_valid_for_every_kind_of_annotator() -> None:
    rng = np.random.default_rng(7)
    crowd = make_crowd(40, noise=0.3, spammers=0.2, rng=rng)
    fps = 10.0
    for trial in range(200):
        n = int(rng.integers(2, 80))
        times = np.sort(rng.uniform(0.0, 8.0, n))
        duration = float(times[-1])
        costs = rng.choice([0.0, 1.0, 5.0], size=n) * rng.uniform(0.5, 1.5, n)
        segments = judge(
            _waypoints(times), costs, crowd[trial % len(crowd)], bad_above=4.0, good_below=0.5,
            duration_s=duration, fps=fps, rng=rng,
        )  # fmt: skip
        n_frames = frame_count(duration, fps)
        assert validate_segments(segments, fps=fps, n_frames=n_frames, max_segments=100) == segments
        for s in segments:
            for t in (s.start_s, s.end_s):
                assert 0.0 <= t <= duration + 1e-9
                assert abs(t * fps - round(t * fps)) < 1e-9  # on a frame boundary
        assert all(a.end_s <= b.start_s for a, b in pairwise(segments))
        assert {s.label for s in segments} <= set(LABELS)


def test_annotators_have_their_own_thresholds_delays_jitter_and_flips() -> None:
    costs = [np.random.default_rng(1).gamma(1.0, size=500)]
    crowd = make_crowd(20, noise=0.1, spammers=0.0, rng=np.random.default_rng(2))
    cuts = personal_thresholds(costs, crowd)
    assert len({bad for bad, _ in cuts}) == len({good for _, good in cuts}) == 20
    assert all(good < bad for bad, good in cuts)
    for field in ("delay_s", "boundary_sd_s", "noise"):
        assert len({getattr(a, field) for a in crowd}) == 20, field
    assert np.mean([a.noise for a in crowd]) == pytest.approx(0.1, rel=0.5)
    plain = make_crowd(5, noise=0.1, spammers=0.0, rng=np.random.default_rng(2), quirks=NO_QUIRKS)
    assert set(personal_thresholds(costs, plain)) == {thresholds(costs)}
    assert {(a.noise, a.boundary_sd_s, a.delay_s) for a in plain} == {(0.1, 0.2, 0.0)}


def test_a_share_of_the_crowd_are_spammers() -> None:
    crowd = make_crowd(10, noise=0.1, spammers=0.3, rng=np.random.default_rng(0))
    assert sum(a.spammer for a in crowd) == 3
    assert [a.id for a in crowd[:2]] == ["sim-0000", "sim-0001"]


def test_noise_free_scores_by_hand() -> None:
    # Pooled costs 0…9: bad at or above the 80 % quantile 7.2, good at or below 3.6.
    costs = [np.array([0.0, 1, 2, 3]), np.array([4.0, 5]), np.array([6.0, 7, 8, 9])]
    assert noise_free_scores(costs).tolist() == [5, 3, 1]


def test_a_pool_of_mostly_zeros_keeps_zero_good() -> None:
    marked = levels(np.array([0.0, 0.0, 2.0]), bad_above=0.0, good_below=0.0)
    assert [LABELS[i] for i in marked] == ["good", "good", "bad"]


# ---- relabelling in memory --------------------------------------------------------


def _pass(tid: str, x: float) -> Labelled:
    """A straight pass across a 10 m room at ``x``, from y = 1 m to 9 m at 0.5 m/s."""
    t = np.arange(0.0, 16.0, 0.1)
    waypoints = np.column_stack([np.full_like(t, x), 1.0 + 0.5 * t, np.zeros_like(t), t])
    return Labelled(tid, WATCHER.id, waypoints, [])


def test_relabel_under_the_proxemic_preference() -> None:
    # The watcher at (6, 5) faces the TV at (0.25, 5): x = 4.5 cuts the sight line near
    # the eyes, x = 9 passes behind, out of every rule's reach.
    room = Room(WATCHER, [_pass("before-the-eyes", 4.5), _pass("behind", 9.0)])
    relabelled = relabel([room], spammers=0.1, preference="proxemic", seed=3)
    labelled = relabelled[0].trajectories
    assert [t.id for t in labelled] == ["before-the-eyes", "behind"]
    assert all(len(t.labels) == 3 for t in labelled)
    median = [aggregate_scores([annotator_score(s) for _, s in t.labels]) for t in labelled]
    assert median == [1.0, 5.0]
    costs = [proxemics.proxemic_cost(t.waypoints, WATCHER) for t in room.trajectories]
    assert noise_free_scores(costs).tolist() == [1, 5]
    with pytest.raises(UnknownPreference, match="planit, proxemic"):
        relabel([room], spammers=0.0, preference="bogus")


def test_relabel_picks_the_preference_by_name() -> None:
    # Someone who does nothing: the PlanIt mixture has no activity to give a cost, the
    # proxemic crowd minds their personal space.
    room = Room(LONE, [_pass("past-them", 5.8), _pass("far", 9.0)])

    def medians(preference: str) -> list[float]:
        rooms = relabel([room], spammers=0.0, preference=preference, seed=0, noise=0.0)
        return [
            aggregate_scores([annotator_score(s) for _, s in t.labels])
            for t in rooms[0].trajectories
        ]

    assert medians("proxemic") == [1.0, 5.0]
    assert medians("planit") == [5.0, 5.0]


def test_the_crowd_labels_with_personal_thresholds() -> None:
    line = _pass("x", 4.5).waypoints
    costs = proxemics.proxemic_cost(line, WATCHER)
    people = make_crowd(6, noise=0.0, spammers=0.0, rng=np.random.default_rng(0))
    crowd = Crowd.judging(people, [costs])
    judged = crowd.label(line, costs, k=10, duration_s=15.9, fps=10.0, rng=np.random.default_rng(1))
    assert sorted(p.id for p, _ in judged) == [p.id for p in people]  # k capped at the crowd
    assert crowd.cuts == personal_thresholds([costs], people)


# ---- the CLI ------------------------------------------------------------------------


@pytest.mark.slow
def test_crowd_simulate_with_the_proxemic_preference(
    settings: Settings, session_factory: SessionFactory
) -> None:
    ids = seed_sampled_rooms(session_factory)
    args = ("crowd", "simulate", "--annotators", "4", "--seed", "1")
    done = run_planit(settings, *args, "--preference", "proxemic")
    assert done.returncode == 0, done.stderr
    assert f"stored {3 * len(ids)} simulated labels (proxemic preference)" in done.stdout
    again = run_planit(settings, *args)  # the planit crowd is another crowd: nothing replays
    assert again.returncode == 0, again.stderr
    assert f"stored {3 * len(ids)} simulated labels (planit preference)" in again.stdout
    with session_factory() as session:
        n_labels = session.scalar(select(func.count()).select_from(LabelSubmission))
        people = set(session.scalars(select(Annotator.external_id)))
    assert n_labels == 6 * len(ids)
    assert {p.rsplit("-", 1)[0] for p in people} == {"sim", "sim-proxemic"}
    wrong = run_planit(settings, *args, "--preference", "bogus")
    assert wrong.returncode == 2
    assert "'planit', 'proxemic'" in wrong.stderr


# ---- the picture --------------------------------------------------------------------


def test_the_side_by_side_picture_has_a_panel_per_room_and_preference() -> None:
    single = preference_map(WATCHER, "proxemic", px_per_m=20)
    both = side_by_side([WATCHER, LONE], ["planit", "proxemic"], px_per_m=20)
    assert both.shape == (2 * single.shape[0], 2 * single.shape[1], 3)
    assert both.dtype == np.uint8
    with pytest.raises(UnknownPreference):
        preference_map(WATCHER, "nope", px_per_m=20)
