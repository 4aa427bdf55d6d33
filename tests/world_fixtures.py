"""A small hand-made room whose every part a test can name."""

from __future__ import annotations

import copy
import math
from typing import Any

_BASE: dict[str, Any] = {
    "id": "test-room",
    "category": "living_room",
    "name": "Test room",
    "room": {"outline": [[0, 0], [6, 0], [6, 5], [0, 5]]},
    "objects": [
        {
            "id": "door-1",
            "type": "door",
            "pose": {"x": 3.0, "y": 0.0, "theta": math.pi / 2},
            "width": 0.9,
            "depth": 0.05,
            "height": 2.05,
        },
        {
            "id": "sofa-1",
            "type": "sofa",
            "pose": {"x": 3.0, "y": 4.52, "theta": -math.pi / 2},
            "width": 2.0,
            "depth": 0.9,
            "height": 0.85,
        },
        {
            "id": "stand-1",
            "type": "tv_stand",
            "pose": {"x": 0.25, "y": 2.5, "theta": 0.0},
            "width": 1.4,
            "depth": 0.45,
            "height": 0.5,
        },
        {
            "id": "tv-1",
            "type": "tv",
            "pose": {"x": 0.25, "y": 2.5, "theta": 0.0},
            "width": 1.1,
            "depth": 0.12,
            "height": 0.65,
            "on": "stand-1",
        },
        {
            "id": "desk-1",
            "type": "desk",
            "pose": {"x": 5.68, "y": 2.5, "theta": math.pi},
            "width": 1.2,
            "depth": 0.6,
            "height": 0.75,
        },
        {
            "id": "laptop-1",
            "type": "laptop",
            "pose": {"x": 5.65, "y": 2.5, "theta": math.pi},
            "width": 0.35,
            "depth": 0.25,
            "height": 0.02,
            "on": "desk-1",
        },
        {
            "id": "chair-1",
            "type": "chair",
            "pose": {"x": 5.05, "y": 2.5, "theta": 0.0},
            "width": 0.5,
            "depth": 0.5,
            "height": 0.9,
        },
        {
            "id": "lamp-1",
            "type": "lamp",
            "pose": {"x": 0.2, "y": 4.78, "theta": -math.pi / 2},
            "width": 0.35,
            "depth": 0.35,
            "height": 1.6,
        },
        {
            "id": "wardrobe-1",
            "type": "wardrobe",
            "pose": {"x": 5.35, "y": 0.3, "theta": math.pi / 2},
            "width": 1.2,
            "depth": 0.6,
            "height": 2.0,
        },
    ],
    "humans": [
        {
            "id": "watcher",
            "pose": {"x": 3.0, "y": 4.4, "theta": -2.6},
            "posture": "sitting",
            "seat": "sofa-1",
        },
        {
            "id": "worker",
            "pose": {"x": 5.05, "y": 2.5, "theta": 0.0},
            "posture": "sitting",
            "seat": "chair-1",
        },
        {"id": "reacher", "pose": {"x": 0.4, "y": 4.2, "theta": 1.2}, "posture": "standing"},
        {"id": "talker-a", "pose": {"x": 2.0, "y": 1.5, "theta": 0.0}, "posture": "standing"},
        {"id": "talker-b", "pose": {"x": 3.5, "y": 1.5, "theta": math.pi}, "posture": "standing"},
    ],
    "activities": [
        {"id": "watching-1", "type": "watching", "human": "watcher", "target": "tv-1"},
        {"id": "working-1", "type": "working", "human": "worker", "target": "laptop-1"},
        {"id": "reaching-1", "type": "reaching", "human": "reacher", "target": "lamp-1"},
        {"id": "interacting-1", "type": "interacting", "human": "talker-a", "target": "talker-b"},
    ],
}


def base_spec() -> dict[str, Any]:
    """A fresh copy of the valid hand-made room, to mutate."""
    return copy.deepcopy(_BASE)


def object_index(spec: dict[str, Any], object_id: str) -> int:
    return next(i for i, o in enumerate(spec["objects"]) if o["id"] == object_id)


def human_index(spec: dict[str, Any], human_id: str) -> int:
    return next(i for i, h in enumerate(spec["humans"]) if h["id"] == human_id)
