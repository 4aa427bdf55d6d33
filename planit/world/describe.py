"""One plain sentence about a room, for the labeling page.

"A person watches TV from the sofa while two others talk by the window."
Built from the spec alone, deterministic.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from planit.world.spec import Activity, EnvironmentSpec
from planit.world.vocabulary import ActivityType, ObjectType, Posture

_NUMBERS = {1: "a person", 2: "two people", 3: "three people", 4: "four people"}
_OTHERS = {1: "another", 2: "two others", 3: "three others", 4: "four others"}
_ROOM_NAMES = {"bedroom": "bedroom", "living_room": "living room"}


def describe(spec: EnvironmentSpec) -> str:
    """A one-sentence description of who is doing what in ``spec``."""
    if not spec.activities:
        return f"An empty {_ROOM_NAMES[spec.category]}."
    groups: dict[tuple[ActivityType, str, str], list[Activity]] = defaultdict(list)
    for activity in spec.activities:
        groups[(activity.type, activity.target, _where(spec, activity))].append(activity)
    clauses: list[str] = []
    people_so_far = 0
    for (kind, _target, where), members in groups.items():
        people = len(members) * (2 if kind is ActivityType.interacting else 1)
        subject = (_NUMBERS if people_so_far == 0 else _OTHERS).get(people, f"{people} people")
        if people_so_far and people == 1:
            subject = "another"
        clauses.append(_clause(kind, subject, people > 1, spec, members[0], where))
        people_so_far += people
    sentence = clauses[0]
    if len(clauses) > 1:
        rest = clauses[1:]
        tail = rest[0] if len(rest) == 1 else ", ".join(rest[:-1]) + " and " + rest[-1]
        sentence = f"{sentence} while {tail}"
    return sentence[0].upper() + sentence[1:] + "."


def _clause(
    kind: ActivityType,
    subject: str,
    plural: bool,
    spec: EnvironmentSpec,
    first: Activity,
    where: str,
) -> str:
    def verb(singular: str, many: str) -> str:
        return many if plural else singular

    target = spec.objects_by_id.get(first.target)
    target_name = _name(target.type) if target else "someone"
    if kind is ActivityType.watching:
        return f"{subject} {verb('watches', 'watch')} TV {where}".rstrip()
    if kind is ActivityType.interacting:
        return f"{subject} {verb('talks', 'talk')} {where}".rstrip()
    if kind is ActivityType.walking:
        return f"{subject} {verb('walks', 'walk')} towards the door"
    if kind is ActivityType.sitting:
        return f"{subject} {verb('sits', 'sit')} on the {target_name}"
    if kind is ActivityType.working:
        at = "laptop at the desk" if target and target.type is ObjectType.laptop else target_name
        return f"{subject} {verb('works', 'work')} on the {at}"
    return f"{subject} {verb('reaches', 'reach')} for the {target_name}"


def _where(spec: EnvironmentSpec, activity: Activity) -> str:
    """A short place phrase: "from the sofa", "standing", "by the window"."""
    human = spec.humans_by_id[activity.human]
    if activity.type is ActivityType.watching:
        if human.posture is Posture.sitting and human.seat:
            return f"from the {_name(spec.objects_by_id[human.seat].type)}"
        return "standing"
    if activity.type is ActivityType.interacting:
        other = spec.humans_by_id[activity.target]
        middle = (human.pose.xy + other.pose.xy) / 2
        landmark = _nearest_landmark(spec, middle)
        return f"by the {landmark}" if landmark else "in the middle of the room"
    return ""


def _nearest_landmark(spec: EnvironmentSpec, point: np.ndarray) -> str | None:
    best, best_d = None, 1.6
    for obj in spec.objects:
        if obj.type in (ObjectType.laptop, ObjectType.rug):
            continue
        d = float(np.linalg.norm(obj.pose.xy - point))
        if d < best_d:
            best, best_d = _name(obj.type), d
    return best


def _name(kind: ObjectType) -> str:
    return {"tv": "TV", "tv_stand": "TV stand"}.get(kind.value, kind.value.replace("_", " "))
