"""Generated rooms are valid, reproducible, varied and posed as their activities demand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planit.dataset import generate_rooms
from planit.world import geometry
from planit.world.describe import describe
from planit.world.generator import generate_environment
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import ActivityType, ObjectType, Posture


@pytest.fixture(scope="module")
def rooms() -> list[EnvironmentSpec]:
    return [r.spec for r in generate_rooms(30, 30, seed=11)]


def test_same_seed_same_rooms() -> None:
    first = [r.model_dump() for r in generate_rooms(2, 2, seed=5)]
    again = [r.model_dump() for r in generate_rooms(2, 2, seed=5)]
    other = [r.model_dump() for r in generate_rooms(2, 2, seed=6)]
    assert first == again
    assert first != other


def test_activity_counts_match_the_paper(rooms: list[EnvironmentSpec]) -> None:
    bedrooms = [len(r.activities) for r in rooms if r.category == "bedroom"]
    living = [len(r.activities) for r in rooms if r.category == "living_room"]
    assert all(1 <= n <= 4 for n in bedrooms + living)
    assert 2.5 <= np.mean(bedrooms) <= 3.5
    assert 1.5 <= np.mean(living) <= 2.5


def test_every_activity_type_occurs(rooms: list[EnvironmentSpec]) -> None:
    seen = {a.type for r in rooms for a in r.activities}
    assert seen == set(ActivityType)


def test_rooms_vary(rooms: list[EnvironmentSpec]) -> None:
    sizes = {tuple(r.room.outline[2]) for r in rooms}
    layouts = {tuple(sorted(o.type.value for o in r.objects)) for r in rooms}
    assert len(sizes) == len(rooms)
    assert len(layouts) > len(rooms) // 2


def _facing_error(theta: float, src: np.ndarray, dst: np.ndarray) -> float:
    want = math.atan2(dst[1] - src[1], dst[0] - src[0])
    return abs(float(geometry.wrap_angle(theta - want)))


def test_people_are_posed_for_their_activity(rooms: list[EnvironmentSpec]) -> None:
    for room in rooms:
        for activity in room.activities:
            human = room.humans_by_id[activity.human]
            target = room.target_position(activity)
            gap = float(np.linalg.norm(target - human.pose.xy))
            kind = activity.type
            if kind in (
                ActivityType.watching,
                ActivityType.walking,
                ActivityType.reaching,
                ActivityType.interacting,
                ActivityType.working,
            ):
                assert _facing_error(human.pose.theta, human.pose.xy, target) < math.radians(2), (
                    room.id,
                    activity.id,
                )
            if kind is ActivityType.interacting:
                other = room.humans_by_id[activity.target]
                assert 1.0 <= gap <= 2.0
                assert _facing_error(other.pose.theta, other.pose.xy, human.pose.xy) < math.radians(
                    2
                )
            if kind is ActivityType.working:
                assert human.posture is Posture.sitting
                assert room.objects_by_id[human.seat or ""].type is ObjectType.chair
            if kind is ActivityType.sitting:
                assert human.posture is Posture.sitting
                assert human.seat == activity.target
            if kind is ActivityType.walking:
                assert human.posture is Posture.walking
            if kind is ActivityType.reaching:
                assert human.posture is Posture.standing
                assert gap < 1.0


def test_description_is_one_sentence(rooms: list[EnvironmentSpec]) -> None:
    for room in rooms[:10]:
        text = describe(room)
        assert text[0].isupper()
        assert text.endswith(".")
        assert text.count(".") == 1


def test_description_reads_well() -> None:
    from tests.world_fixtures import base_spec

    spec = EnvironmentSpec.model_validate(base_spec())
    assert describe(spec) == (
        "A person watches TV from the sofa while another works on the laptop at the desk, "
        "another reaches for the lamp and two others talk by the door."
    )


def test_unknown_category_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown category 'kitchen'"):
        generate_environment("kitchen", np.random.default_rng(0), env_id="k")
