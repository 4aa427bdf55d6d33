"""People as articulated mannequins: joints placed by posture and activity, limbs between them.

A person is built in their own frame (facing +x, feet on z = 0) from joint
positions — hips, knees, ankles, shoulders, elbows, hands, neck, head — and
drawn as a torso box, a head, and cylinders for the limbs. Postures: standing,
sitting on a seat of a given height, walking (legs and arms swing with the gait
phase); activities add to it (a reacher raises an arm towards the target, a
worker's hands reach the keyboard, a talker gestures).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planit.render.shapes import RGBA, Part, box, place, segment
from planit.world.vocabulary import ActivityType, Posture

SKIN: tuple[RGBA, ...] = ((0.96, 0.8, 0.69, 1.0), (0.78, 0.57, 0.42, 1.0), (0.55, 0.38, 0.26, 1.0))
SHIRTS: tuple[RGBA, ...] = (
    (0.85, 0.2, 0.2, 1.0),
    (0.2, 0.55, 0.3, 1.0),
    (0.95, 0.6, 0.1, 1.0),
    (0.55, 0.25, 0.65, 1.0),
    (0.1, 0.6, 0.7, 1.0),
    (0.9, 0.85, 0.2, 1.0),
)
TROUSERS: tuple[RGBA, ...] = ((0.15, 0.2, 0.35, 1.0), (0.25, 0.25, 0.25, 1.0), (0.4, 0.3, 0.2, 1.0))
HAIR: RGBA = (0.15, 0.1, 0.05, 1.0)
SHOE: RGBA = (0.1, 0.1, 0.1, 1.0)

HIP_HEIGHT = 0.92
THIGH = 0.45
SHIN = 0.44
TORSO = 0.52
UPPER_ARM = 0.3
FOREARM = 0.28
SHOULDER_HALF = 0.2
HIP_HALF = 0.1


@dataclass(frozen=True)
class Look:
    """A person's colours, varied by their index in the room."""

    skin: RGBA
    shirt: RGBA
    trousers: RGBA

    @classmethod
    def for_index(cls, index: int) -> Look:
        return cls(
            SKIN[index % len(SKIN)], SHIRTS[index % len(SHIRTS)], TROUSERS[index % len(TROUSERS)]
        )


def _v(x: float, y: float, z: float) -> np.ndarray:
    return np.array([x, y, z], dtype=float)


def mannequin(
    posture: Posture,
    activity: ActivityType | None,
    look: Look,
    *,
    seat_height: float = 0.5,
    gait_phase: float | None = None,
) -> list[Part]:
    """Parts of one person in their own frame (facing +x, standing on z = 0)."""
    parts: list[Part] = []
    if posture is Posture.sitting:
        pelvis_z = seat_height + 0.08
        hips = [_v(0.0, s * HIP_HALF, pelvis_z) for s in (1, -1)]
        knees = [h + _v(THIGH, 0, 0) for h in hips]
        ankles = [k + _v(0.05, 0, -(pelvis_z - 0.08)) for k in knees]
        lean = 0.0
    else:
        swing = 0.0 if gait_phase is None else math.sin(gait_phase)
        hips = [_v(0.0, s * HIP_HALF, HIP_HEIGHT) for s in (1, -1)]
        knees, ankles = [], []
        for side, hip in zip((1, -1), hips, strict=True):
            angle = math.radians(25) * swing * side
            knee = hip + THIGH * _v(math.sin(angle), 0, -math.cos(angle))
            bend = math.radians(20) * max(0.0, swing * side) if gait_phase is not None else 0.0
            ankle = knee + SHIN * _v(math.sin(angle - bend), 0, -math.cos(angle - bend))
            knees.append(knee)
            ankles.append(ankle)
        lean = 0.03 if gait_phase is not None else 0.0
        pelvis_z = HIP_HEIGHT
    chest = _v(lean, 0, pelvis_z + TORSO)
    shoulders = [chest + _v(0, s * SHOULDER_HALF, -0.06) for s in (1, -1)]
    hands, elbows = _arms(posture, activity, shoulders, gait_phase)

    for hip, knee, ankle in zip(hips, knees, ankles, strict=True):
        parts.append(segment(hip, knee, 0.07, look.trousers))
        parts.append(segment(knee, ankle, 0.055, look.trousers))
        parts.append(box(ankle[0] + 0.05, ankle[1], 0.04, 0.24, 0.1, 0.08, SHOE))
    parts.append(
        box(lean / 2, 0, pelvis_z + TORSO / 2, 0.22, 2 * SHOULDER_HALF + 0.02, TORSO, look.shirt)
    )
    parts.append(box(0, 0, pelvis_z, 0.22, 2 * HIP_HALF + 0.12, 0.14, look.trousers))
    for shoulder, elbow, hand in zip(shoulders, elbows, hands, strict=True):
        parts.append(segment(shoulder, elbow, 0.05, look.shirt))
        parts.append(segment(elbow, hand, 0.04, look.skin))
        parts.append(Part("sphere", (0.045,), look.skin, tuple(hand)))
    neck = chest + _v(0, 0, 0.06)
    head = chest + _v(0.02, 0, 0.2)
    parts.append(segment(chest, neck, 0.045, look.skin))
    parts.append(Part("sphere", (0.11,), look.skin, (float(head[0]), 0.0, float(head[2]))))
    parts.append(Part("sphere", (0.1,), HAIR, (float(head[0]) - 0.03, 0.0, float(head[2]) + 0.04)))
    # A nose, so that which way they face reads from any camera.
    parts.append(box(float(head[0]) + 0.11, 0, float(head[2]), 0.04, 0.03, 0.04, look.skin))
    return parts


def _arms(
    posture: Posture,
    activity: ActivityType | None,
    shoulders: list[np.ndarray],
    gait_phase: float | None,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Hands and elbows, (left, right)."""
    hands: list[np.ndarray] = []
    elbows: list[np.ndarray] = []
    for side, shoulder in zip((1, -1), shoulders, strict=True):
        if activity is ActivityType.reaching and side == -1:
            # Right arm raised forward and up, towards the lamp or shelf.
            elbow = shoulder + UPPER_ARM * _v(0.7, 0.0, 0.7)
            hand = elbow + FOREARM * _v(0.6, 0.0, 0.8)
        elif activity is ActivityType.working:
            elbow = shoulder + UPPER_ARM * _v(0.35, -side * 0.1, -0.93)
            hand = elbow + FOREARM * _v(1.0, side * -0.25, 0.1)
        elif posture is Posture.sitting:
            elbow = shoulder + UPPER_ARM * _v(0.25, 0.05 * side, -0.97)
            hand = elbow + FOREARM * _v(0.95, 0.0, -0.3)
        elif activity is ActivityType.interacting and side == 1:
            elbow = shoulder + UPPER_ARM * _v(0.1, 0.1, -0.99)
            hand = elbow + FOREARM * _v(0.85, 0.1, 0.5)
        else:
            swing = 0.0 if gait_phase is None else -math.sin(gait_phase) * side
            angle = math.radians(20) * swing
            elbow = shoulder + UPPER_ARM * _v(math.sin(angle), 0.08 * side, -math.cos(angle))
            hand = elbow + FOREARM * _v(math.sin(angle) + 0.15, 0.02 * side, -math.cos(angle))
        hands.append(hand)
        elbows.append(elbow)
    return hands, elbows


def placed_mannequin(
    x: float,
    y: float,
    theta: float,
    posture: Posture,
    activity: ActivityType | None,
    look: Look,
    *,
    seat_height: float = 0.5,
    gait_phase: float | None = None,
) -> list[Part]:
    """:func:`mannequin` moved to floor position (x, y), facing ``theta``."""
    local = mannequin(posture, activity, look, seat_height=seat_height, gait_phase=gait_phase)
    return [place(part, x, y, theta) for part in local]
