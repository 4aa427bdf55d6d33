"""Waypoints in the local frame of an activity instance (PLANIT_MODEL.md, "Local frame").

For a human at p_h and a target at p_o: e_x points from the human to the target
(the human's facing if the two coincide), e_y is e_x turned +90°. A waypoint t
gets a human-side unit vector x_h, a target-side unit vector x_o (the same at
p_o with axis -e_x), an edge coordinate d̄ = ((t - p_h)·e_x)/|p_o - p_h| and a
distance r = |t - p_h|. A waypoint exactly on p_h (or p_o) has no direction;
it gets the axis direction (1, 0), a measure-zero choice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planit.affordance.densities import FloatArray
from planit.affordance.params import PRESENCE, TYPE_INDEX
from planit.world.spec import EnvironmentSpec

IntArray = NDArray[np.int64]

#: Below this distance (metres) two points are the same point.
COINCIDENT_M = 1e-9
#: Smallest distance, metres, in the 1/r of a close-proximity term read as a planar density
#: (``AffordanceParams.planar``): a standing person's body radius (docs/environments.md).
#: No waypoint comes that close (the PR2's centre stays 0.6 m or more from a person's), so
#: it only keeps a cost map finite, and without a spike, inside the person.
PLANAR_R_FLOOR_M = 0.25
#: Where a presence instance's target sits ahead of its person, metres (only its direction
#: matters: a close-proximity term depends on the distance to the person).
PRESENCE_AHEAD_M = 0.5


@dataclass(frozen=True)
class Instances:
    """Activity instances: type index (I,), human and target positions (I, 2), facing (I,)."""

    type_index: IntArray
    human: FloatArray
    target: FloatArray
    facing: FloatArray

    def __len__(self) -> int:
        return len(self.type_index)


def instances_of(spec: EnvironmentSpec, *, presence: bool = False) -> Instances:
    """The activity instances of one room, in the spec's order.

    With ``presence`` (beyond the paper, :mod:`planit.affordance.params`), one
    ``presence`` instance per person follows, its target :data:`PRESENCE_AHEAD_M`
    ahead of them so that its frame is the person's own facing frame.
    """
    humans = spec.humans_by_id
    rows = [
        (
            TYPE_INDEX[a.type],
            humans[a.human].pose.xy,
            spec.target_position(a),
            humans[a.human].pose.theta,
        )
        for a in spec.activities
    ]
    if presence:
        for h in spec.humans:
            ahead = PRESENCE_AHEAD_M * np.array([np.cos(h.pose.theta), np.sin(h.pose.theta)])
            rows.append((PRESENCE, h.pose.xy, h.pose.xy + ahead, h.pose.theta))
    if not rows:
        empty = np.zeros((0, 2))
        return Instances(np.zeros(0, dtype=np.int64), empty, empty, np.zeros(0))
    types, human, target, facing = zip(*rows, strict=True)
    return Instances(
        np.asarray(types, dtype=np.int64),
        np.asarray(human, dtype=float),
        np.asarray(target, dtype=float),
        np.asarray(facing, dtype=float),
    )


@dataclass(frozen=True)
class PairFeatures:
    """Features of (waypoint, instance) pairs, each array with leading length P."""

    type_index: IntArray  # (P,)
    xh: FloatArray  # (P, 2) unit vectors
    xo: FloatArray  # (P, 2) unit vectors
    dbar: FloatArray  # (P,)
    r: FloatArray  # (P,) metres
    lateral: FloatArray  # (P,) metres off the human-target line, (t - p_h) · e_y

    def __len__(self) -> int:
        return len(self.type_index)

    def take(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> PairFeatures:
        return PairFeatures(
            self.type_index[index],
            self.xh[index],
            self.xo[index],
            self.dbar[index],
            self.r[index],
            self.lateral[index],
        )


def _normalised(v: FloatArray) -> FloatArray:
    norm = np.hypot(v[:, 0], v[:, 1])
    ok = norm > COINCIDENT_M
    # Divide everything and patch the rare coincident rows: boolean gathers of every row
    # were a third of a 5 cm cost map's time (docs/api.md); the values are the same.
    out: FloatArray = v / np.where(ok, norm, 1.0)[:, None]
    if not ok.all():
        out[~ok] = (1.0, 0.0)
    return out


def pair_features(
    points: FloatArray,
    human: FloatArray,
    target: FloatArray,
    facing: FloatArray,
    type_index: IntArray,
) -> PairFeatures:
    """Features of P pairs.

    ``points``, ``human``, ``target``: (P, 2); ``facing`` (radians), ``type_index``: (P,).
    """
    axis = target - human
    d_ho = np.hypot(axis[:, 0], axis[:, 1])
    apart = d_ho > COINCIDENT_M
    ex = np.where(
        apart[:, None],
        axis / np.where(apart, d_ho, 1.0)[:, None],
        np.stack([np.cos(facing), np.sin(facing)], axis=1),
    )
    ey = np.stack([-ex[:, 1], ex[:, 0]], axis=1)
    from_h = points - human
    from_o = points - target
    local_h = np.stack([(from_h * ex).sum(1), (from_h * ey).sum(1)], axis=1)
    # The target frame's axes are -e_x and -e_y (e_y of -e_x turned +90°).
    local_o = -np.stack([(from_o * ex).sum(1), (from_o * ey).sum(1)], axis=1)
    return PairFeatures(
        type_index=np.asarray(type_index, dtype=np.int64),
        xh=_normalised(local_h),
        xo=_normalised(local_o),
        dbar=local_h[:, 0] / np.where(apart, d_ho, 1.0),
        r=np.hypot(from_h[:, 0], from_h[:, 1]),
        lateral=local_h[:, 1],
    )


def grid_features(points: FloatArray, instances: Instances) -> PairFeatures:
    """Features of every point with every instance: P = N x I pairs, point-major."""
    n, m = len(points), len(instances)
    return pair_features(
        np.repeat(points, m, axis=0),
        np.tile(instances.human, (n, 1)),
        np.tile(instances.target, (n, 1)),
        np.tile(instances.facing, n),
        np.tile(instances.type_index, n),
    )
