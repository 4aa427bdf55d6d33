"""Generated rooms are valid, reproducible, varied and posed as their activities demand."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from planit.dataset import generate_rooms
from planit.planning.sampler import is_navigable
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


def _specs_digest(rooms: list[EnvironmentSpec]) -> str:
    text = "".join(
        json.dumps(spec.model_dump(mode="json"), separators=(",", ":")) + "\n" for spec in rooms
    )
    return hashlib.sha256(text.encode()).hexdigest()


#: sha256 of the compact JSON specs, one a line, computed with the generator as it was
#: before the free-standing seat option existed (seed, bedrooms, living rooms).
DEFAULT_DIGESTS = {
    (0, 0, 8): "37a17b07bad93f623fafacf6bc424a1b2edac6e88d503bef5ebc7bccebd10949",
    (1, 3, 3): "a87a92ecef89d5da93aef4174f01f3bf785a67acb80ef1223f1ff883b6bbcac8",
    (11, 2, 2): "fd98726a39154ac6c2bddb87fb6c7a84e016de2c5bb28bf9fcde292fd756f3fb",
}


@pytest.mark.parametrize(("seed", "bedrooms", "living_rooms"), list(DEFAULT_DIGESTS))
def test_the_default_rooms_are_unchanged(seed: int, bedrooms: int, living_rooms: int) -> None:
    """The evaluation reports and docs depend on these rooms staying byte-identical."""
    default = [r.spec for r in generate_rooms(bedrooms, living_rooms, seed=seed)]
    off = [r.spec for r in generate_rooms(bedrooms, living_rooms, seed=seed, free_standing_seat=0)]
    assert off == default
    assert _specs_digest(default) == DEFAULT_DIGESTS[(seed, bedrooms, living_rooms)]


def _free_standing_watchers(spec: EnvironmentSpec) -> list[str]:
    """Ids of the seats with a TV watcher on them and 0.9 m or more to every wall."""
    width, depth = spec.room.outline[2]
    seats = []
    for activity in spec.activities:
        seat_id = spec.humans_by_id[activity.human].seat
        if activity.type is not ActivityType.watching or seat_id is None:
            continue
        corners = spec.objects_by_id[seat_id].corners()
        x, y = corners[:, 0], corners[:, 1]
        if min(x.min(), y.min(), width - x.max(), depth - y.max()) >= 0.9:
            seats.append(seat_id)
    return seats


def test_free_standing_seats_have_a_watcher_and_room_around_them() -> None:
    rooms = generate_rooms(2, 6, seed=0, free_standing_seat=1.0)
    default = generate_rooms(2, 6, seed=0)
    # Bedrooms never get one, and a living room that draws none is the default room.
    for on, off in zip(rooms, default, strict=True):
        if on.spec.category == "bedroom" or not _free_standing_watchers(on.spec):
            assert on.spec == off.spec
    with_seat = [r.spec for r in rooms if _free_standing_watchers(r.spec)]
    assert len(with_seat) >= 3
    for spec in with_seat:
        assert is_navigable(spec)
        for seat_id in _free_standing_watchers(spec):
            seat = spec.objects_by_id[seat_id]
            assert seat.type in (ObjectType.armchair, ObjectType.sofa)
            tv = next(o for o in spec.objects if o.type is ObjectType.tv)
            assert 2.0 - 0.01 <= float(np.linalg.norm(seat.pose.xy - tv.pose.xy)) <= 3.0 + 0.01
            assert _facing_error(seat.pose.theta, seat.pose.xy, tv.pose.xy) < math.radians(1)


@pytest.mark.parametrize("p", [-0.1, 1.5, math.nan])
def test_a_free_standing_seat_probability_outside_0_1_is_refused(p: float) -> None:
    with pytest.raises(ValueError, match="free_standing_seat"):
        generate_environment(
            "living_room", np.random.default_rng(0), env_id="l", free_standing_seat=p
        )
