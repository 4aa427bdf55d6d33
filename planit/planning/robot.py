"""The PR2 base as the planner sees it."""

from __future__ import annotations

#: Side of the PR2's square base, metres (Willow Garage spec).
PR2_BASE_SIDE_M = 0.668
#: Extra room kept around the base when planning and checking, metres.
SAFETY_MARGIN_M = 0.05
#: Side of the square that must stay free of furniture, walls and people.
FOOTPRINT_SIDE_M = PR2_BASE_SIDE_M + 2 * SAFETY_MARGIN_M
#: Radius of the disk inscribed in the footprint: the planner's clearance test.
INSCRIBED_RADIUS_M = FOOTPRINT_SIDE_M / 2
#: Default walking speed of the robot, metres per second.
DEFAULT_SPEED_MPS = 0.5
