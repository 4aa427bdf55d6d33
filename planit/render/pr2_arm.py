"""Our PR2 with a jointed right arm, for the manipulation videos and inverse kinematics.

The base, torso, head and left arm are the fixed-joint pieces of
:mod:`planit.render.pr2` (same look, same place); the right arm is a chain of
the real PR2's seven revolute joints with its link offsets:

=====================  ==========================  =====  ==================
joint                  origin in the parent (m)    axis   limits (rad)
=====================  ==========================  =====  ==================
r_shoulder_pan         (0, -0.188, 0.94) on base   z      -2.2854 .. 0.7146
r_shoulder_lift        (0.1, 0, 0)                 y      -0.5236 .. 1.3963
r_upper_arm_roll       (0, 0, 0)                   x      -3.9 .. 0.8
r_elbow_flex           (0.4, 0, 0)                 y      -2.3213 .. 0
r_forearm_roll         (0, 0, 0)                   x      -pi .. pi
r_wrist_flex           (0.321, 0, 0)               y      -2.18 .. 0
r_wrist_roll           (0, 0, 0)                   x      -pi .. pi
=====================  ==========================  =====  ==================

then the gripper tool point, fixed 0.18 m ahead of the wrist, between the
fingertips (the end effector of :mod:`planit.manipulation.reach`). At zero
angles the arm points straight forward (+x), as on the real robot.

Decisions not from the real robot (also in docs/rendering.md):

- The shoulder is at 0.94 m, where our model draws it (the real PR2's is at
  0.79 m torso down and rises with the torso up to 1.12 m); the torso does
  not move.
- The forearm and wrist rolls are continuous on the real robot; here they are
  limited to one turn, -pi .. pi, which loses no pose.
- The navigation videos keep the fixed-joint model of :mod:`planit.render.pr2`
  (their renders stay byte for byte what they were); this model's rest angles
  (:data:`REST_ANGLES`) hold the right arm down and forward, gripper level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planit.render.pr2 import (
    BASE_LINK_XML,
    DARK,
    GREY,
    HALF_PI,
    LIGHT,
    WHITE,
    Link,
    arm_links,
    body_links,
    box_geometry,
    cylinder_geometry,
    link_xml,
    materials_xml,
    sphere_geometry,
    write_urdf,
)

FloatArray = np.ndarray

#: The shoulder pan axis in the base frame (x forward, y left, z up; floor at 0).
SHOULDER_M = (0.0, -0.188, 0.94)
UPPER_ARM_M = 0.4
FOREARM_M = 0.321
#: From the wrist roll axis to the point between the fingertips.
GRIPPER_M = 0.18
#: Fingers' half gap: a held object sits between them.
FINGER_GAP_M = 0.03


@dataclass(frozen=True)
class ArmJoint:
    name: str
    origin: tuple[float, float, float]  # in the parent link's frame
    axis: tuple[float, float, float]
    lower: float
    upper: float
    visuals: tuple[Link, ...]  # the child link's pieces, in its own frame


def _joints() -> tuple[ArmJoint, ...]:
    pi = math.pi
    x_cyl = (0.0, HALF_PI, 0.0)  # a URDF cylinder (along z) turned to lie along x
    return (
        ArmJoint(
            "r_shoulder_pan",
            SHOULDER_M,
            (0, 0, 1),
            -2.2854,
            0.7146,
            (Link("v", sphere_geometry(0.12), (0.0, 0.0, 0.0), colour=WHITE),),
        ),
        ArmJoint(
            "r_shoulder_lift",
            (0.1, 0.0, 0.0),
            (0, 1, 0),
            -0.5236,
            1.3963,
            (Link("v", cylinder_geometry(0.09, 0.18), (-0.08, 0, 0), (HALF_PI, 0, 0), LIGHT),),
        ),
        ArmJoint(
            "r_upper_arm_roll",
            (0.0, 0.0, 0.0),
            (1, 0, 0),
            -3.9,
            0.8,
            (Link("v", cylinder_geometry(0.07, 0.36), (0.2, 0, 0), x_cyl, WHITE),),
        ),
        ArmJoint(
            "r_elbow_flex",
            (UPPER_ARM_M, 0.0, 0.0),
            (0, 1, 0),
            -2.3213,
            0.0,
            (Link("v", sphere_geometry(0.07), (0.0, 0.0, 0.0), colour=GREY),),
        ),
        ArmJoint(
            "r_forearm_roll",
            (0.0, 0.0, 0.0),
            (1, 0, 0),
            -pi,
            pi,
            (Link("v", cylinder_geometry(0.055, 0.3), (0.16, 0, 0), x_cyl, LIGHT),),
        ),
        ArmJoint(
            "r_wrist_flex",
            (FOREARM_M, 0.0, 0.0),
            (0, 1, 0),
            -2.18,
            0.0,
            (Link("v", cylinder_geometry(0.045, 0.08), (0.0, 0, 0), x_cyl, GREY),),
        ),
        ArmJoint(
            "r_wrist_roll",
            (0.0, 0.0, 0.0),
            (1, 0, 0),
            -pi,
            pi,
            (
                Link("v", box_geometry(0.08, 0.1, 0.06), (0.08, 0.0, 0.0), colour=DARK),
                Link(
                    "v",
                    box_geometry(0.09, 0.015, 0.02),
                    (0.145, FINGER_GAP_M, 0.0),
                    colour=GREY,
                ),
                Link(
                    "v",
                    box_geometry(0.09, 0.015, 0.02),
                    (0.145, -FINGER_GAP_M, 0.0),
                    colour=GREY,
                ),
            ),
        ),
    )


JOINTS = _joints()
JOINT_NAMES = tuple(f"{j.name}_joint" for j in JOINTS)
LOWER = np.array([j.lower for j in JOINTS])
UPPER = np.array([j.upper for j in JOINTS])
#: The end effector: the point between the fingertips.
TOOL_LINK = "r_gripper_tool_frame"
#: Right arm down and forward, forearm and gripper level (in the limits).
REST_ANGLES = np.array([0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0])


def pr2_arm_urdf() -> str:
    """The URDF text of our PR2 with the jointed right arm."""
    fixed = [*body_links(), *arm_links("l")]
    every = fixed + [v for joint in JOINTS for v in joint.visuals]
    out = ['<?xml version="1.0"?>', '<robot name="planit_pr2_arm">']
    lines, material = materials_xml(every)
    out += [*lines, BASE_LINK_XML]
    for link in fixed:
        out += link_xml(link.name, [link], material)
        out.append(
            f'  <joint name="{link.name}_joint" type="fixed"><parent link="base_link"/>'
            f'<child link="{link.name}"/></joint>'
        )
    parent = "base_link"
    for joint in JOINTS:
        child = f"{joint.name}_link"
        out += link_xml(child, list(joint.visuals), material)
        xyz = " ".join(f"{v:.4f}" for v in joint.origin)
        axis = " ".join(str(v) for v in joint.axis)
        out.append(
            f'  <joint name="{joint.name}_joint" type="revolute"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>'
            f'<limit lower="{joint.lower}" upper="{joint.upper}" effort="30" velocity="3"/>'
            "</joint>"
        )
        parent = child
    out += link_xml(TOOL_LINK, [], material)
    out.append(
        f'  <joint name="{TOOL_LINK}_joint" type="fixed"><parent link="{parent}"/>'
        f'<child link="{TOOL_LINK}"/><origin xyz="{GRIPPER_M} 0 0" rpy="0 0 0"/></joint>'
    )
    out.append("</robot>")
    return "\n".join(out) + "\n"


def pr2_arm_urdf_path() -> Path:
    """The arm model's URDF in a temporary file named by its content, for ``loadURDF``."""
    return write_urdf(pr2_arm_urdf(), "planit_pr2_arm")


def _rotation(axis: tuple[float, float, float], angle: float) -> FloatArray:
    """Rotation matrix (3, 3) about a coordinate ``axis`` by ``angle`` (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    rotation: FloatArray = (
        np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross
    )
    return rotation


def tool_pose(angles: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Forward kinematics in numpy: the tool point (3,) and its frame (3, 3) in the base frame.

    ``angles`` (7,) in :data:`JOINTS` order. The frame's columns are the gripper's
    x (pointing out of the fingers), y (the fingers' closing direction) and z.
    """
    rotation = np.eye(3)
    position = np.zeros(3)
    for joint, angle in zip(JOINTS, np.asarray(angles, dtype=float), strict=True):
        position = position + rotation @ np.asarray(joint.origin)
        rotation = rotation @ _rotation(joint.axis, float(angle))
    return position + rotation @ np.array([GRIPPER_M, 0.0, 0.0]), rotation
