"""The PR2's jointed right arm and inverse kinematics on it, checked against numpy kinematics."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pybullet
import pytest

from planit.manipulation.generator import generate_scene
from planit.manipulation.pipeline import reach_hook
from planit.manipulation.reach import (
    AXIS_TOL_RAD,
    POSITION_TOL_M,
    UnreachableError,
    base_lattice,
    reachability_for,
    reachable,
    solve_path,
    solver,
)
from planit.manipulation.spec import HeldPath, ManipulationScene, RobotPose
from planit.manipulation.trajectories import sample_path
from planit.render.pr2 import pr2_urdf_path
from planit.render.pr2_arm import (
    FOREARM_M,
    GRIPPER_M,
    JOINT_NAMES,
    LOWER,
    SHOULDER_M,
    UPPER,
    UPPER_ARM_M,
    pr2_arm_urdf_path,
    tool_pose,
)

#: Away from the limits by this much, so random poses are not all at a corner.
INSET = 0.05


def _load(path: str) -> tuple[int, int]:
    client = pybullet.connect(pybullet.DIRECT)
    return client, pybullet.loadURDF(path, useFixedBase=True, physicsClientId=client)


def _joints(client: int, robot: int) -> dict[str, tuple[int, int, float, float, str]]:
    out = {}
    for i in range(pybullet.getNumJoints(robot, physicsClientId=client)):
        info = pybullet.getJointInfo(robot, i, physicsClientId=client)
        out[info[1].decode()] = (i, info[2], info[8], info[9], info[12].decode())
    return out


def _random_angles(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(LOWER + INSET, UPPER - INSET, size=(n, 7))


def _yaw(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _scene(robot: RobotPose, kind: str = "knife") -> ManipulationScene:
    return ManipulationScene.model_validate(
        {
            "id": "ik",
            "surface": {"center": (robot.x + 0.8, robot.y), "size": (0.8, 1.2)},
            "people": [{"id": "p", "posture": "seated", "position": (robot.x + 1.6, robot.y)}],
            "robot": robot.model_dump(),
            "held": {"kind": kind, "attributes": ["sharp" if kind == "knife" else "liquid"]},
            "workspace": ((robot.x + 0.4, robot.y - 0.6, 0.8), (robot.x + 1.0, robot.y, 1.3)),
        }
    )


def test_the_arm_has_the_pr2_joints_and_limits() -> None:
    client, robot = _load(str(pr2_arm_urdf_path()))
    try:
        joints = _joints(client, robot)
        movable = {name: j for name, j in joints.items() if j[1] != pybullet.JOINT_FIXED}
        assert set(movable) == set(JOINT_NAMES)
        for name, lower, upper in zip(JOINT_NAMES, LOWER, UPPER, strict=True):
            assert movable[name][1] == pybullet.JOINT_REVOLUTE
            assert (movable[name][2], movable[name][3]) == pytest.approx((lower, upper))
        assert movable["r_shoulder_pan_joint"][2:4] == pytest.approx((-2.2854, 0.7146))
        assert movable["r_elbow_flex_joint"][2:4] == pytest.approx((-2.3213, 0.0))
    finally:
        pybullet.disconnect(client)


def test_pybullet_kinematics_match_numpy_and_the_link_lengths() -> None:
    client, robot = _load(str(pr2_arm_urdf_path()))
    try:
        joints = _joints(client, robot)
        tool = next(j[0] for j in joints.values() if j[4] == "r_gripper_tool_frame")
        elbow = joints["r_elbow_flex_joint"][0]
        wrist = joints["r_wrist_flex_joint"][0]
        lift = joints["r_shoulder_lift_joint"][0]
        for q in _random_angles(8, seed=0):
            for name, angle in zip(JOINT_NAMES, q, strict=True):
                pybullet.resetJointState(robot, joints[name][0], angle, physicsClientId=client)

            def at(link: int) -> np.ndarray:
                state = pybullet.getLinkState(
                    robot, link, computeForwardKinematics=True, physicsClientId=client
                )
                return np.array(state[4])

            position, frame = tool_pose(q)
            state = pybullet.getLinkState(
                robot, tool, computeForwardKinematics=True, physicsClientId=client
            )
            assert np.array(state[4]) == pytest.approx(position, abs=1e-6)
            bullet_frame = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            assert bullet_frame == pytest.approx(frame, abs=1e-6)
            assert np.linalg.norm(at(elbow) - at(lift)) == pytest.approx(UPPER_ARM_M, abs=1e-6)
            assert np.linalg.norm(at(wrist) - at(elbow)) == pytest.approx(FOREARM_M, abs=1e-6)
            assert np.linalg.norm(position - at(wrist)) == pytest.approx(GRIPPER_M, abs=1e-6)
        straight, _ = tool_pose(np.zeros(7))  # at zero the arm points straight ahead
        reach = 0.1 + UPPER_ARM_M + FOREARM_M + GRIPPER_M
        assert straight == pytest.approx(np.array(SHOULDER_M) + np.array([reach, 0, 0]))
    finally:
        pybullet.disconnect(client)


def test_the_body_is_the_navigation_model() -> None:
    """The arm model keeps the navigation PR2's fixed pieces where they were; the
    navigation model keeps fixed joints only."""

    def visuals(path: str) -> tuple[dict[str, tuple[Any, ...]], list[int]]:
        client, robot = _load(path)
        try:
            joints = _joints(client, robot)
            names = {j[0]: j[4] for j in joints.values()}
            kinds = [j[1] for j in joints.values()]
            shapes = {
                names[s[1]]: (s[2], tuple(np.round(s[3], 4)), tuple(np.round(s[5], 4)), s[7])
                for s in pybullet.getVisualShapeData(robot, physicsClientId=client)
                if s[1] in names
            }
        finally:
            pybullet.disconnect(client)
        return shapes, kinds

    navigation, navigation_kinds = visuals(str(pr2_urdf_path()))
    arm, _ = visuals(str(pr2_arm_urdf_path()))
    assert set(navigation_kinds) == {pybullet.JOINT_FIXED}
    kept = {name for name in navigation if not name.startswith("r_")}
    assert len(kept) >= 20
    assert {name: navigation[name] for name in kept} == {name: arm[name] for name in kept}


def test_reachable_points_are_reached_within_the_limits() -> None:
    arm = solver()
    for q in _random_angles(12, seed=1):
        target, frame = tool_pose(q)
        reach = arm.solve(target)
        assert np.all(reach.angles >= LOWER)
        assert np.all(reach.angles <= UPPER)
        got, _ = tool_pose(reach.angles)  # numpy kinematics, not the solver's own check
        assert np.linalg.norm(got - target) < POSITION_TOL_M
        assert reach.position_error_m == pytest.approx(np.linalg.norm(got - target), abs=1e-6)
        with_axis = arm.solve(target, axis=frame[:, 0], column=0)
        got, got_frame = tool_pose(with_axis.angles)
        assert np.linalg.norm(got - target) < POSITION_TOL_M
        assert math.acos(min(1.0, float(got_frame[:, 0] @ frame[:, 0]))) < AXIS_TOL_RAD


def test_far_points_are_unreachable_and_the_robot_pose_counts() -> None:
    robot = RobotPose(x=2.0, y=1.0, theta=math.pi / 2)  # facing +y
    ahead = np.array([2.0 + 0.188, 1.0 + 0.7, 0.95])  # in front of the right shoulder
    assert reachable(robot, ahead)
    assert not reachable(robot, ahead + np.array([0.0, 2.0, 0.0]))
    assert not reachable(robot, np.array([2.0 + 0.188, 1.0 - 0.7, 0.95]))  # behind it
    check = reachability_for(_scene(robot))
    assert check(ahead)
    assert not check(ahead + np.array([2.0, 0.0, 0.0]))


def test_solve_path_follows_a_straight_path_and_names_the_unreachable() -> None:
    robot = RobotPose(x=0.5, y=-0.2, theta=0.3)
    scene = _scene(robot)
    start, end = np.array([0.6, -0.3, 0.1]), np.array([0.75, 0.0, 0.3])  # base frame, above z0
    base = np.array([robot.x, robot.y, 0.9])
    rotate = _yaw(robot.theta)
    positions = [base + rotate @ (start + (end - start) * s) for s in np.linspace(0, 1, 6)]
    axis = rotate @ np.array([1.0, 0.0, 0.0])
    path = HeldPath(
        positions=[tuple(p) for p in positions], axes=[tuple(axis)] * 6, times=list(range(6))
    )
    arm = solve_path(scene, path)
    assert arm.angles.shape == (6, 7)
    assert np.all(arm.angles >= LOWER)
    assert np.all(arm.angles <= UPPER)
    for q, p in zip(arm.angles, positions, strict=True):
        tip, frame = tool_pose(q)
        room = np.array([robot.x, robot.y, 0.0]) + rotate @ tip
        assert np.linalg.norm(room - p) < POSITION_TOL_M
        assert math.acos(min(1.0, float((rotate @ frame[:, 0]) @ axis))) < AXIS_TOL_RAD
    far = [tuple(p) for p in positions]
    far[2] = (positions[2][0] + 2.0, positions[2][1], positions[2][2])
    far[4] = (positions[4][0], positions[4][1], positions[4][2] + 2.0)
    with pytest.raises(UnreachableError) as caught:
        solve_path(scene, HeldPath(positions=far, axes=path.axes, times=path.times))
    assert caught.value.waypoints == [2, 4]


def test_the_grid_agrees_with_exact_reachability() -> None:
    scene = _scene(RobotPose(x=0.0, y=0.0, theta=0.0))
    grid = reachability_for(scene, grid_step_m=0.1)
    exact = reachability_for(scene)
    lower, upper = scene.workspace
    points = np.random.default_rng(4).uniform(lower, upper, size=(40, 3))
    answers = np.array([[grid(p), exact(p)] for p in points])
    assert not np.any(answers[:, 0] & ~answers[:, 1])  # never reachable where it is not
    assert answers[:, 0].sum() >= 0.8 * answers[:, 1].sum()
    assert 0 < answers[:, 1].sum() < len(points)  # the box has both kinds of point


def test_the_lattice_is_shared_by_robot_poses_and_never_more_generous_than_exact() -> None:
    step = 0.05
    here, there = RobotPose(x=0.0, y=0.0, theta=0.0), RobotPose(x=1.5, y=-0.5, theta=1.2)
    lattice = base_lattice(step)
    first = reachability_for(_scene(here), grid_step_m=step)
    points = np.random.default_rng(5).uniform([0.1, -0.9, 0.5], [1.1, 0.5, 1.5], size=(30, 3))
    answers = np.array([[first(p), reachable(here, p)] for p in points])
    assert not np.any(answers[:, 0] & ~answers[:, 1])
    assert answers[:, 0].sum() >= 0.7 * answers[:, 1].sum() > 0
    solved = lattice.solved
    # The same base-frame points seen from another robot pose need no new inverse kinematics.
    c, s = math.cos(there.theta), math.sin(there.theta)
    x, y = points[:, 0], points[:, 1]
    moved = np.column_stack([there.x + c * x - s * y, there.y + s * x + c * y, points[:, 2]])
    second = reachability_for(_scene(there), grid_step_m=step)
    assert [second(p) for p in moved] == answers[:, 0].tolist()
    assert lattice.solved == solved


def test_paths_drawn_with_the_ik_hook_are_solvable() -> None:
    rng = np.random.default_rng(3)
    scene = generate_scene(rng, "hot_mug")
    path = sample_path(rng, scene, reach_hook("ik")(scene))
    # Every 4th waypoint: solve_path searches every seed and roll where a held axis is out
    # of reach (about a third of a random path's), 0.7 s a waypoint; the positions are
    # what the hook answers for.
    keep = slice(0, None, 4)
    short = HeldPath(positions=path.positions[keep], axes=path.axes[keep], times=path.times[keep])
    arm = solve_path(scene, short)  # raises UnreachableError naming any missed waypoint
    assert arm.angles.shape == (len(short.times), 7)
    assert np.all(arm.position_error_m <= POSITION_TOL_M)


def test_generated_glasses_and_mugs_are_held_upright_and_knives_along_the_gripper() -> None:
    from planit.manipulation.generator import HELD_KINDS
    from planit.manipulation.reach import grip_axis
    from planit.manipulation.spec import HeldObject

    axes = {
        kind: grip_axis(HeldObject(kind=kind, attributes=attributes, length=length))
        for kind, (attributes, length) in HELD_KINDS.items()
    }
    assert axes["glass_of_water"] == 2
    assert axes["hot_mug"] == 2
    assert axes["knife"] == 0
